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

With a dead time ``d`` in ``[0, Ts)`` (the command of step k acts from
``t_k + d`` until ``t_{k+1} + d``, as over a real transport; the engine measures
``d``, ``docs/model_based.md``) the map is, with ``e(s) = exp(-s/tau)`` and
``h = Ts/n``,

    y/u = kappa q^-1 (n0 + n1 q^-1 + n2 q^-2) / (1 - a q^-1),
    p = mean_m [m h <= d ? 1 - e(m h) : e(m h - d) - e(m h)],  q = 1 - c - p,
    bc = 1 - e(Ts - d),  bp = e(Ts - d) - a,
    n0 = q,  n1 = c bc + p - a q,  n2 = c bp - a p,

the fractional delay of :func:`sampled_plant_polynomials` (``d = 0`` gives
the structure above: ``n2 = 0``). The C++ controller's own model is the same
(``cpp/include/retherm/control/model_based.h``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["sampled_plant_coefficients", "sampled_plant_polynomials"]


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


def sampled_plant_polynomials(
    tau_ms: float, kappa_c_per_mw: float, ts_s: float = 1e-3, oa_per_step: int = 3, dead_time_us: float = 0.0
):
    """The sampled plant with a dead time as polynomials in ``z`` (descending powers).

    Parameters
    ----------
    tau_ms, kappa_c_per_mw : float
        The site.
    ts_s : float
        Control period, s.
    oa_per_step : int
        OA samples averaged per control period.
    dead_time_us : float
        From a step's newest sample to the laser applying its command, us,
        in ``[0, Ts)``.

    Returns
    -------
    num, den : ndarray
        ``G(z) = num(z) / den(z)``: ``[b0, b1]`` over ``[1, a1, 0]`` when the
        dead time is 0 (:func:`sampled_plant_coefficients`), else
        ``kappa [n0, n1, n2]`` over ``[1, -a, 0, 0]`` (module doc).

    Raises
    ------
    ValueError
        A time constant that is not > 0, or a dead time outside ``[0, Ts)``.
    """
    d = float(dead_time_us) * 1e-6
    if not 0.0 <= d < ts_s:
        raise ValueError(f"dead_time_us = {dead_time_us!r} is invalid: must be in [0, {ts_s * 1e6:g})")
    if d == 0.0:
        b0, b1, a1 = (float(v) for v in sampled_plant_coefficients(tau_ms, kappa_c_per_mw, ts_s, oa_per_step))
        return np.array([b0, b1]), np.array([1.0, a1, 0.0])
    tau_s = float(tau_ms) * 1e-3
    if not tau_s > 0:
        raise ValueError(f"tau_ms must be > 0, got {tau_ms!r}")

    def e(t):
        return np.exp(-np.asarray(t, dtype=float) / tau_s)

    a = float(e(ts_s))
    t = np.arange(1, oa_per_step + 1) * ts_s / oa_per_step
    c = float(np.mean(e(t)))
    p = float(np.mean(np.where(t <= d, 1.0 - e(t), e(np.maximum(t - d, 0.0)) - e(t))))
    q = 1.0 - c - p
    ed = float(e(ts_s - d))
    bc, bp = 1.0 - ed, ed - a
    k = float(kappa_c_per_mw)
    num = k * np.array([q, c * bc + p - a * q, c * bp - a * p])
    return num, np.array([1.0, -a, 0.0, 0.0])
