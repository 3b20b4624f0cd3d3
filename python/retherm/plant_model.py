"""The first-order site as the engine sees it, sampled exactly.

Physics (the paper's Eq. 2): ``tau d(dT)/dt = -dT + kappa P_L``. The engine
steps every ``Ts`` on the mean of the ``n`` OA samples of the last period
(at the end of each n-th of it) and applies its command at once, held for
the next period. The map from power to averaged temperature rise is then
exactly (docs/engine.md)

    y/u = q^-1 (b0 + b1 q^-1) / (1 + a1 q^-1),
    a = exp(-Ts/tau), a1 = -a, c = mean(exp(-m Ts / (n tau)), m = 1..n),
    b0 = kappa (1 - c), b1 = c kappa (1 - a) - a b0.

One function, used by the identification's data generator and by the
synthesis; the C++ simulation (``retherm._core``) agrees with it to ~1e-14.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sampled_plant_coefficients"]


def sampled_plant_coefficients(tau_ms, kappa_c_per_mw, ts_s: float = 1e-3, oa_per_step: int = 3):
    """Coefficients ``(b0, b1, a1)`` of the sampled first-order plant.

    Parameters
    ----------
    tau_ms : array_like
        Time constant(s), ms (> 0).
    kappa_c_per_mw : array_like
        Static gain(s), degC per mW (broadcast against `tau_ms`).
    ts_s : float
        Control period, s.
    oa_per_step : int
        OA samples averaged per control period (3 at 3 kHz / 1 kHz).

    Returns
    -------
    b0, b1, a1 : ndarray
        ``y/u = q^-1 (b0 + b1 q^-1) / (1 + a1 q^-1)``.

    Raises
    ------
    ValueError
        If a time constant is not > 0.
    """
    tau_s = np.asarray(tau_ms, dtype=float) * 1e-3
    kappa = np.asarray(kappa_c_per_mw, dtype=float)
    if np.any(~(tau_s > 0)):
        raise ValueError(f"tau_ms must be > 0, got {np.asarray(tau_ms)}")
    a = np.exp(-ts_s / tau_s)
    m = np.arange(1, oa_per_step + 1)
    c = np.mean(np.exp(-np.multiply.outer(1.0 / tau_s, m * ts_s / oa_per_step)), axis=-1)
    b0 = kappa * (1.0 - c)
    b1 = c * kappa * (1.0 - a) - a * b0
    return np.broadcast_arrays(b0, b1, -a)
