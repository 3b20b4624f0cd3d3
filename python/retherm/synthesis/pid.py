"""The discrete PID exactly as the engine runs it (cpp/include/retherm/control/pid.h).

.. math::

    K(z) = K_p \\left(1 + \\frac{T_s}{T_i} I(z) + \\frac{T_d}{T_s} D(z)\\right),

with the integrator ``I(z)``

* ``trapezoidal``:    ``(z + 1) / (2 (z - 1))`` (the paper's, reproduces its Td),
* ``forward_euler``:  ``1 / (z - 1)``,
* ``backward_euler``: ``z / (z - 1)``,

and the backward-difference derivative ``D(z) = (z - 1) / z``.  The decision
variables are ``(Kp [mW/degC], Ti [s], Td [s])``; Td may be negative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retherm import _core, paper

from .uncertainty import TS_S

__all__ = ["INTEGRATOR_FORMS", "DERIVATIVE_FORM", "Pid", "PAPER_PID"]

# The numerator N(z) of I(z) = N(z) / (z - 1) (descending powers) of each of
# the engine's integrator forms: the maths is here, the names are the engine's.
_NUMERATORS = {
    _core.IntegratorForm.kTrapezoidal: (0.5, 0.5),
    _core.IntegratorForm.kForwardEuler: (0.0, 1.0),
    _core.IntegratorForm.kBackwardEuler: (1.0, 0.0),
}

#: the engine's integrator form names (its config spelling) and their numerator ``N(z)``;
#: a form the engine gains without a numerator here fails at import, not in a synthesis
INTEGRATOR_FORMS = {name: np.array(_NUMERATORS[form]) for name, form in _core.INTEGRATOR_FORM_NAMES.items()}

#: the engine's only derivative form, by its config name
DERIVATIVE_FORM = _core.Name(_core.DerivativeForm.kBackwardDifference)


@dataclass(frozen=True)
class Pid:
    """A discrete PID in the engine's parallel form.

    Attributes
    ----------
    kp_mw_per_c : float
        Proportional gain, mW per degC.
    ti_s : float
        Integral time, s (> 0).
    td_s : float
        Derivative time, s (may be negative).
    ts_s : float
        Sample time, s.
    integrator : str
        One of :data:`INTEGRATOR_FORMS`.
    derivative : str
        :data:`DERIVATIVE_FORM` (the only form the engine has).
    """

    kp_mw_per_c: float
    ti_s: float
    td_s: float
    ts_s: float = TS_S
    integrator: str = _core.Name(_core.IntegratorForm.kTrapezoidal)
    derivative: str = DERIVATIVE_FORM

    def __post_init__(self):
        if self.integrator not in INTEGRATOR_FORMS:
            raise ValueError(f"integrator must be one of {sorted(INTEGRATOR_FORMS)}, got {self.integrator!r}")
        if self.derivative != DERIVATIVE_FORM:
            raise ValueError(f"derivative must be {DERIVATIVE_FORM!r}, got {self.derivative!r}")
        if not self.ti_s > 0:
            raise ValueError(f"ti_s must be > 0, got {self.ti_s}")

    # -- parameter vectors ---------------------------------------------------------------
    @property
    def params(self) -> np.ndarray:
        """``[Kp, Ti, Td]`` (mW/degC, s, s)."""
        return np.array([self.kp_mw_per_c, self.ti_s, self.td_s])

    def with_params(self, params) -> Pid:
        """A copy with ``[Kp, Ti, Td]`` replaced."""
        kp, ti, td = (float(v) for v in params)
        return Pid(kp, ti, td, self.ts_s, self.integrator, self.derivative)

    # -- transfer function -----------------------------------------------------------------
    def tf_coefficients(self):
        """``(num, den)`` of K(z), descending powers of z; ``den = z (z - 1)``."""
        kp, ti, td, ts = self.kp_mw_per_c, self.ti_s, self.td_s, self.ts_s
        n_i = INTEGRATOR_FORMS[self.integrator]
        # K = Kp [z(z-1) + (Ts/Ti) z N(z) + (Td/Ts)(z-1)^2] / (z (z-1))
        num = kp * (np.array([1.0, -1.0, 0.0]) + (ts / ti) * np.r_[n_i, 0.0] + (td / ts) * np.array([1.0, -2.0, 1.0]))
        return num, np.array([1.0, -1.0, 0.0])

    def to_control(self):
        """K(z) as a python-control transfer function (dt in s)."""
        import control

        num, den = self.tf_coefficients()
        return control.tf(num, den, self.ts_s)

    def response(self, z):
        """K(z) at complex points `z`, and its partial derivatives.

        Returns
        -------
        k : ndarray
            K(z).
        dk : ndarray
            ``dK/d[Kp, Ti, Td]`` stacked on a new last axis (3).
        """
        kp, ti, td, ts = self.kp_mw_per_c, self.ti_s, self.td_s, self.ts_s
        n_i = INTEGRATOR_FORMS[self.integrator]
        i_z = (n_i[0] * z + n_i[1]) / (z - 1.0)
        d_z = (z - 1.0) / z
        base = 1.0 + (ts / ti) * i_z + (td / ts) * d_z
        k = kp * base
        dk = np.stack([base, -kp * ts / ti**2 * i_z, kp / ts * d_z], axis=-1)
        return k, dk

    def describe(self) -> str:
        """Kp, Ti, Td in the engine's units and in the paper's (min)."""
        return (
            f"Kp = {self.kp_mw_per_c:.5g} mW/degC, Ti = {self.ti_s * 1e3:.5g} ms, "
            f"Td = {self.td_s * 1e3:.5g} ms ({self.integrator}, {self.derivative})"
        )


#: the paper's PID: Kp = 2.0673, Ti = 9.1690e-5 min, Td = -8.3629e-6 min (retherm.paper)
PAPER_PID = Pid(paper.PID_KP_MW_PER_C, paper.PID_TI_MIN * 60.0, paper.PID_TD_MIN * 60.0)
