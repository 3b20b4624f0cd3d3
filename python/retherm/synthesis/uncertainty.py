"""The plant family: the first-order thermal model sampled as the engine sees it.

Physics (the paper's Eq. 2): ``tau dT/dt = -dT + kappa P_L``.  The engine
steps at ``Ts = 1 ms`` on the mean of the ``n = 3`` OA samples of the last
period and applies its command at once, held for the next period.  The map
from power to averaged temperature is then exactly the paper's model with
``nk = 1``,

.. math::

    \\frac{y}{u} = q^{-1} \\frac{b_0 + b_1 q^{-1}}{1 + a_1 q^{-1}}, \\quad
    a = e^{-T_s/\\tau},\\; a_1 = -a,\\;
    c = \\frac{1}{n}\\sum_{m=1}^{n} e^{-m T_s / (n \\tau)},\\;
    b_0 = \\kappa (1 - c),\\; b_1 = c \\kappa (1 - a) - a b_0 .

In descending powers of z: ``G(z) = (b0 z + b1) / (z^2 + a1 z)``.  Both
``b0`` and ``b1`` are proportional to kappa, so kappa is a pure loop gain.

The uncertainty set, the band of the tau-kappa correlation (Eq. 4), is
:class:`retherm.band.UncertaintySet` (re-exported here).
"""

from __future__ import annotations

from retherm.band import UncertaintySet
from retherm.plant_model import sampled_plant_coefficients, sampled_plant_polynomials

from .errors import UncertaintySetError

__all__ = ["TS_S", "UncertaintySet", "plant_coefficients", "plant_polynomials", "plant_tf"]

#: the engine's sample time, s
TS_S = 1e-3


def plant_coefficients(tau_ms, kappa_c_per_mw, ts_s: float = TS_S, oa_per_step: int = 3):
    """Coefficients ``(b0, b1, a1)`` of the sampled first-order plant.

    See :func:`retherm.plant_model.sampled_plant_coefficients`; raises
    :class:`UncertaintySetError` for a time constant that is not > 0.
    """
    try:
        return sampled_plant_coefficients(tau_ms, kappa_c_per_mw, ts_s, oa_per_step)
    except ValueError as e:
        raise UncertaintySetError(str(e)) from e


def plant_polynomials(
    tau_ms: float, kappa_c_per_mw: float, ts_s: float = TS_S, oa_per_step: int = 3, dead_time_us: float = 0.0
):
    """``(num, den)`` of the sampled plant in z, with a dead time (a fractional delay).

    See :func:`retherm.plant_model.sampled_plant_polynomials`; raises
    :class:`UncertaintySetError` for a time constant that is not > 0 or a dead
    time outside ``[0, Ts)``.
    """
    try:
        return sampled_plant_polynomials(tau_ms, kappa_c_per_mw, ts_s, oa_per_step, dead_time_us)
    except ValueError as e:
        raise UncertaintySetError(str(e)) from e


def plant_tf(tau_ms: float, kappa_c_per_mw: float, ts_s: float = TS_S, oa_per_step: int = 3, dead_time_us: float = 0.0):
    """The sampled plant as a python-control transfer function (dt in s), with a dead time."""
    import control

    num, den = plant_polynomials(tau_ms, kappa_c_per_mw, ts_s, oa_per_step, dead_time_us)
    return control.tf(num, den, ts_s)
