"""Weights and the generalized plant of the paper's Fig. 7.

Reading of Fig. 7 used here (the paper does not draw the signals out in
words; this is the reading under which its PID has gamma ~ 5.258):

* ``r`` (the aim) enters through the reference shaping filter ``W_R``; the
  shaped reference is the one the loop tracks, and ``W_R`` is part of the
  implementation (the engine's prefilter),
* ``d`` is an *output* disturbance: it adds to the plant output before the
  comparison, so the control error is ``e = W_R r - (G u + d)``,
* ``z_S = W_S e`` and ``z_K = W_K u``, and ``u = K e``.

Then, with ``S = 1 / (1 + G K)``,

.. math::

    T_{zw} = \\begin{bmatrix} W_K K S \\\\ W_S S \\end{bmatrix}
             \\begin{bmatrix} W_R & -1 \\end{bmatrix},

a rank-one 2 x 2 transfer matrix.  The performance index the paper's
figure corresponds to is the ``d`` column, ``||[W_K K S; W_S S]||_inf``
(``channels="d"``, the default).  The whole ``w = [r, d]`` channel
(``channels="rd"``) has ``sigma_max = |[W_K K S; W_S S]| sqrt(1 + |W_R|^2)``;
it is larger at low frequency, where ``|W_R| ~ 1``, and is reported beside.
``disturbance="input"`` (``d`` added to the plant input, ``e = W_R r -
G (u + d)``) is available for comparison; then the ``d`` column is
``-[W_K K S; W_S S] G``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

from retherm import paper

from .errors import UncertaintySetError
from .uncertainty import TS_S

__all__ = ["Weights", "PAPER_WEIGHTS", "generalized_plant", "closed_loop"]


def _arr(x):
    return np.atleast_1d(np.asarray(x, dtype=float))


@dataclass(frozen=True)
class Weights:
    """The shaping filters, numerators and denominators in descending powers of z.

    Defaults are the paper's (:mod:`retherm.paper`):
    ``W_S = (0.0975 z + 0.0775) / (z - 0.9998)``,
    ``W_K = (2.6224 z - 2.0364) / (z + 0.9534)``,
    ``W_R = (0.0089 z + 0.0083) / (z^2 - 1.7770 z + 0.7943)``.
    """

    ws_num: tuple = paper.WS_NUM
    ws_den: tuple = paper.WS_DEN
    wk_num: tuple = paper.WK_NUM
    wk_den: tuple = paper.WK_DEN
    wr_num: tuple = paper.PREFILTER_NUM
    wr_den: tuple = paper.PREFILTER_DEN
    ts_s: float = TS_S
    source: str = field(default="paper", compare=False)

    def __post_init__(self):
        for name in ("ws", "wk", "wr"):
            num, den = _arr(getattr(self, name + "_num")), _arr(getattr(self, name + "_den"))
            if not (num.size and den.size and np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
                raise UncertaintySetError(f"weight {name}: {name}_num {num}, {name}_den {den}: finite and non-empty")
            if not np.any(num != 0):
                raise UncertaintySetError(f"weight {name}: {name}_num is zero")
            if den[0] == 0 or len(num) > len(den):
                raise UncertaintySetError(f"weight {name}: improper or zero leading denominator")
            if np.any(np.abs(np.roots(den)) >= 1.0):
                raise UncertaintySetError(f"weight {name}: denominator {den} is not stable")

    @classmethod
    def from_toml(cls, path) -> Weights:
        """Read ``[weights]`` with keys ``ws_num, ws_den, wk_num, wk_den, wr_num, wr_den``
        (any missing key keeps the paper's value)."""
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise UncertaintySetError(f"{path}: cannot read weights: {exc}") from exc
        sec = doc.get("weights", doc)
        allowed = {"ws_num", "ws_den", "wk_num", "wk_den", "wr_num", "wr_den"}
        unknown = set(sec) - allowed
        if unknown:
            raise UncertaintySetError(f"{path}: unknown weight keys {sorted(unknown)}")
        coeffs = {}
        for k, v in sec.items():
            if not (isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
                raise UncertaintySetError(f"{path}: weights.{k} = {v!r}: must be an array of numbers")
            coeffs[k] = tuple(float(x) for x in v)
        try:
            return cls(**coeffs, source=str(path))
        except UncertaintySetError as exc:
            raise UncertaintySetError(f"{path}: {exc}") from exc

    def response(self, z):
        """``(W_S, W_K, W_R)`` at complex points `z`."""

        def ev(num, den):
            return np.polyval(_arr(num), z) / np.polyval(_arr(den), z)

        return (ev(self.ws_num, self.ws_den), ev(self.wk_num, self.wk_den), ev(self.wr_num, self.wr_den))

    def to_control(self):
        """``(W_S, W_K, W_R)`` as python-control transfer functions."""
        import control

        return (
            control.tf(_arr(self.ws_num), _arr(self.ws_den), self.ts_s),
            control.tf(_arr(self.wk_num), _arr(self.wk_den), self.ts_s),
            control.tf(_arr(self.wr_num), _arr(self.wr_den), self.ts_s),
        )

    def to_dict(self) -> dict:
        """Plain dict for provenance."""
        return {k: list(getattr(self, k)) for k in ("ws_num", "ws_den", "wk_num", "wk_den", "wr_num", "wr_den")}


#: the paper's weights (Section 3)
PAPER_WEIGHTS = Weights()


def generalized_plant(plant, weights: Weights = PAPER_WEIGHTS, disturbance: str = "output"):
    """The generalized plant P of Fig. 7 as a python-control state-space system.

    Parameters
    ----------
    plant : control.TransferFunction or control.StateSpace
        The sampled plant G (power in mW to temperature rise in degC).
    weights : Weights
    disturbance : {"output", "input"}
        Where ``d`` enters (see the module docstring).

    Returns
    -------
    control.StateSpace
        Inputs ``[r, d, u]``, outputs ``[z_K, z_S, e]``.
    """
    import control

    if disturbance not in ("output", "input"):
        raise ValueError(f"disturbance must be 'output' or 'input', got {disturbance!r}")
    ws, wk, wr = weights.to_control()
    g = control.ss(plant, inputs="ug", outputs="yg", name="G")
    wr = control.ss(wr, inputs="r", outputs="rf", name="WR")
    ws = control.ss(ws, inputs="e", outputs="zS", name="WS")
    wk = control.ss(wk, inputs="u", outputs="zK", name="WK")
    if disturbance == "output":
        sum_e = control.summing_junction(["rf", "-yg", "-d"], "e", name="sum_e")
        sum_u = control.summing_junction(["u"], "ug", name="sum_u")
    else:
        sum_e = control.summing_junction(["rf", "-yg"], "e", name="sum_e")
        sum_u = control.summing_junction(["u", "d"], "ug", name="sum_u")
    return control.interconnect(
        [g, wr, ws, wk, sum_e, sum_u],
        inplist=["r", "d", "u"],
        outlist=["zK", "zS", "e"],
        inputs=["r", "d", "u"],
        outputs=["zK", "zS", "e"],
        name="P",
    )


def closed_loop(plant, pid, weights: Weights = PAPER_WEIGHTS, disturbance: str = "output", channels: str = "d"):
    """``T_zw`` of Fig. 7 closed by the PID, as a python-control state-space system.

    Parameters
    ----------
    plant : control LTI
        The sampled plant G.
    pid : Pid
    weights : Weights
    disturbance : {"output", "input"}
    channels : {"d", "rd"}
        ``"d"``: the ``d -> [z_K, z_S]`` column (the default index);
        ``"rd"``: the whole ``[r, d] -> [z_K, z_S]`` map.
    """
    import control

    p = generalized_plant(plant, weights, disturbance)
    t = p.lft(control.ss(pid.to_control()), ny=1, nu=1)
    if channels == "d":
        return t[:, 1]
    if channels == "rd":
        return t
    raise ValueError(f"channels must be 'd' or 'rd', got {channels!r}")
