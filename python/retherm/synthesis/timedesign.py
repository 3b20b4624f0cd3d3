"""Time-domain design: tune the PID and a prefilter on the worst shots over the band.

The objective is the worst case over a design grid of the band (log tau x
band edges and middle) and of aims (30-50 degC) of the rise time ("time to
aim") and the overshoot M of the *true* site temperature, through the C++
engine (``retherm._core.SimulateShotMetrics``: power limit, anti-windup,
averaging and prefilter exactly as the engine runs them).  The H-infinity
check is kept as constraints: every scenario loop stable and the norm
``||[W_K K S; W_S S]||_inf`` on a fixed scenario set no higher than
`gamma_max` (by default the paper's PID's worst case); the final designs are
re-verified over the continuous band.

The trade-off between the two worst cases is traced by epsilon-constraint
scalarisation: for a sequence of caps on worst rise, minimise worst M
subject to ``worst rise <= cap`` (penalty, Nelder-Mead, continuation from
the previous cap's design).  The chosen design is the one at the
reference (paper) design's own worst rise: no slower than the paper's at its
worst site, and as little overshoot as can be had there.

Variables: ``[ln Kp, ln(Ti/Ts), Td/Ts, a1, a2, beta, g]`` with the
prefilter ``g (1 + a1 + a2) / (1 + beta) (z + beta) / (z^2 + a1 z + a2)``
(DC gain ``g``).  The paper's ``W_R`` is ``a1 = -1.777, a2 = 0.7943,
beta = 0.9326, g = 0.9942``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from retherm import paper

from .family import LoopFamily
from .hinfnorm import default_grid
from .pid import Pid
from .uncertainty import UncertaintySet
from .verify import engine_config, shot_grid, simulated_metrics_table
from .weights import PAPER_WEIGHTS, Weights

__all__ = ["Prefilter", "TimeDesign", "TimeObjective", "time_synthesis"]


@dataclass(frozen=True)
class Prefilter:
    """A reference prefilter ``num(z) / den(z)`` (descending powers of z)."""

    num: tuple
    den: tuple

    @classmethod
    def from_vars(cls, a1, a2, beta, g):
        """Second order with one zero and DC gain `g`."""
        c = g * (1.0 + a1 + a2) / (1.0 + beta)
        return cls((c, c * beta), (1.0, a1, a2))

    def to_vars(self):
        """``(a1, a2, beta, g)`` of a second-order prefilter with one zero."""
        n, d = np.asarray(self.num, float), np.asarray(self.den, float)
        n, d = n / d[0], d / d[0]
        return np.array([d[1], d[2], n[1] / n[0], n.sum() / d.sum()])

    @property
    def dc_gain(self) -> float:
        """``num(1) / den(1)``."""
        return float(np.sum(self.num) / np.sum(self.den))

    def is_stable(self, radius_max: float = 0.999) -> bool:
        """Poles strictly inside ``|z| < radius_max``."""
        return bool(np.all(np.abs(np.roots(self.den)) < radius_max))

    def describe(self) -> str:
        """The coefficients."""
        return (
            "num = ["
            + ", ".join(f"{v:.6g}" for v in self.num)
            + "], den = ["
            + ", ".join(f"{v:.6g}" for v in self.den)
            + f"] (DC gain {self.dc_gain:.4f})"
        )


#: the paper's W_R as a prefilter
PAPER_PREFILTER = Prefilter(paper.PREFILTER_NUM, paper.PREFILTER_DEN)


def _encode(pid: Pid, pf: Prefilter):
    return np.r_[np.log(pid.kp_mw_per_c), np.log(pid.ti_s / pid.ts_s), pid.td_s / pid.ts_s, pf.to_vars()]


def _decode(v, template: Pid):
    ts = template.ts_s
    pid = template.with_params([np.exp(v[0]), ts * np.exp(v[1]), ts * v[2]])
    return pid, Prefilter.from_vars(*v[3:7])


@dataclass
class TimeDesign:
    """A point of the time-domain trade-off.

    Attributes
    ----------
    pid, prefilter
    worst_rise_ms, worst_overshoot_pct : float
        Worst true-temperature figures on the design grid.
    gamma : float
        Norm on the H-infinity scenario set.
    m_cap : float
        The cap (on worst rise, ms) it was designed for.
    """

    pid: Pid
    prefilter: Prefilter
    worst_rise_ms: float
    worst_overshoot_pct: float
    gamma: float
    m_cap: float = float("nan")


class TimeObjective:
    """Worst-case shot figures of (PID, prefilter) on a design grid, with the H-inf check.

    Parameters
    ----------
    uset : UncertaintySet
    base : EngineConfig, optional
        Limits etc. of the engine (default the paper's).
    template : Pid
        PID form.
    gamma_max : float
        Bound on the norm over `hinf_scenarios`.
    grid : (n_tau, n_kappa, aims)
    duration_ms : float
    hinf_grid : (n_tau, n_kappa)
        Scenario set of the H-infinity check.
    channels, disturbance : str
        Performance channel and disturbance entry of the H-infinity check
        (as for the H-infinity design).
    dc_range : (float, float)
        Allowed prefilter DC gain (default [0.99, 1]: above 1 the loop would
        buy a shorter rise by settling above the aim; the paper's W_R has 0.9942).
    """

    def __init__(
        self,
        uset: UncertaintySet,
        template: Pid,
        gamma_max: float,
        base=None,
        weights: Weights = PAPER_WEIGHTS,
        grid=(10, 3, (30.0, 35.0, 40.0, 45.0, 50.0)),
        duration_ms: float = 200.0,
        hinf_grid=(6, 3),
        dc_range=(0.99, 1.0),
        channels: str = "d",
        disturbance: str = "output",
    ):
        self.uset, self.template, self.gamma_max, self.base = uset, template, gamma_max, base
        self.duration_ms = duration_ms
        self.tau, self.kap, self.aim = shot_grid(uset, grid[0], grid[1], grid[2])
        self.hinf = LoopFamily(
            *uset.grid(*hinf_grid),
            weights=weights,
            channels=channels,
            disturbance=disturbance,
            grid=default_grid(150),
            iterations=10,
        )
        self.dc_range = dc_range
        self._cfg = engine_config(template, None, base)
        self.evaluations = 0

    def add_shots(self, tau_ms, kappa, aim_c):
        """Add shots to the design grid (worst sites found on a verification grid)."""
        self.tau = np.r_[self.tau, tau_ms]
        self.kap = np.r_[self.kap, kappa]
        self.aim = np.r_[self.aim, aim_c]

    def figures(self, pid: Pid, pf: Prefilter):
        """``(worst_rise_ms, worst_M_pct, gamma, shortfall_c)`` on the design grid.

        ``worst_rise_ms`` is ``inf`` when a shot never reaches its aim;
        ``shortfall_c`` is then the largest ``aim - max T`` (degC).
        """
        self.evaluations += 1
        if not pf.is_stable() or not self.dc_range[0] <= pf.dc_gain <= self.dc_range[1] or not pid.ti_s > 0:
            return np.inf, np.inf, np.inf, np.inf
        if np.any(self.hinf.spectral_radius(pid) >= 0.999):
            return np.inf, np.inf, np.inf, np.inf
        try:
            cfg = engine_config(pid, (pf.num, pf.den), self._cfg, copy=False)
        except ValueError:
            return np.inf, np.inf, np.inf, np.inf
        m = simulated_metrics_table(cfg, self.tau, self.kap, self.aim, self.duration_ms)
        rise = m[:, 5]
        over = m[:, 6]
        if np.any(m[:, 4] != 0):
            return np.inf, np.inf, np.inf, np.inf
        # M < 0 means the aim was never reached: max T = aim (1 + M/100) (T in degC)
        short = np.max(np.maximum(0.0, -over / 100.0 * self.aim))
        rise_w = np.inf if np.any(~np.isfinite(rise)) else float(np.max(rise))
        gamma = float(np.max(self.hinf.peaks(pid, n_peaks=3)[0]))
        return rise_w, float(np.max(over)), gamma, float(short)

    def penalised(self, v, mode: str, cap: float):
        """Scalar objective of variables `v` (see the module docstring)."""
        pid, pf = _decode(v, self.template)
        if not np.all(np.isfinite(v)) or abs(v[2]) > 3 or abs(v[5]) > 5:
            return 1e9
        rise, over, gamma, short = self.figures(pid, pf)
        if not np.isfinite(gamma):
            return 1e9
        rise_p = rise if np.isfinite(rise) else self.duration_ms + 100.0 * short
        pen_g = 1e3 * max(0.0, gamma - self.gamma_max)
        if mode == "rise":
            return rise_p + 20.0 * max(0.0, over - cap) + pen_g
        return over + 5.0 * max(0.0, rise_p - cap) + pen_g


def _nelder_mead(fun, v0, maxfev, scale):
    sim = [v0] + [v0 + np.eye(v0.size)[i] * scale[i] for i in range(v0.size)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = minimize(
            fun,
            v0,
            method="Nelder-Mead",
            options={
                "maxfev": maxfev,
                "initial_simplex": np.array(sim),
                "xatol": 1e-6,
                "fatol": 1e-4,
                "adaptive": True,
            },
        )
    return res.x, res.fun


class _TimeSearch:
    """The state of one :func:`time_synthesis` run: the objective, the verification grid, the points verified.

    Built in the order the run needs it: the reference's figures on the design grid (with no H-infinity
    bound) give the default bound, the bounded objective, then the dense verification grid with the
    design grid's aims.
    """

    def __init__(self, uset, reference_pid, reference_prefilter, gamma_max, base, weights, verify_grid, objective_kw):
        self.obj0 = TimeObjective(uset, reference_pid, np.inf, base, weights, **objective_kw)
        r_rise, r_over, r_gamma, _ = self.obj0.figures(reference_pid, reference_prefilter)
        self.gamma_max = r_gamma if gamma_max is None else gamma_max
        self.obj = TimeObjective(uset, reference_pid, self.gamma_max * (1.0 - 1e-3), base, weights, **objective_kw)
        aims = tuple(sorted(set(self.obj.aim.tolist())))
        self.vt, self.vk, self.va = shot_grid(uset, verify_grid[0], verify_grid[1], aims)
        self.cfg_v = engine_config(reference_pid, None, base)
        self.reference = TimeDesign(reference_pid, reference_prefilter, r_rise, r_over, r_gamma)
        self.r_rise = r_rise
        self.reference_pid = reference_pid
        self.scale = np.array([0.15, 0.3, 0.1, 0.02, 0.02, 0.05, 0.005])
        self.points = []

    def _design(self, v, cap):
        """Variables `v` as a design with figures on the verification grid, and what the augmentation needs;
        ``None`` when it fails the H-infinity check on the design grid."""
        obj = self.obj
        pid, pf = _decode(v, self.reference_pid)
        rise, over, gamma, _ = obj.figures(pid, pf)
        if not (np.isfinite(gamma) and gamma <= self.gamma_max):
            return None
        m = simulated_metrics_table(
            engine_config(pid, (pf.num, pf.den), self.cfg_v, copy=False), self.vt, self.vk, self.va, obj.duration_ms
        )
        rise_all = np.where(np.isfinite(m[:, 5]), m[:, 5], np.inf)
        rise_v = float(np.max(rise_all))
        d = TimeDesign(pid, pf, rise_v, float(np.max(m[:, 6])), gamma, float(cap))
        return d, rise, over, rise_all, m

    def verified(self, v, cap):
        """The design of `v` on the verification grid, kept as a point of the front (``None``: H-inf fails)."""
        res = self._design(v, cap)
        if res is None:
            return None
        d = res[0]
        self.points.append(d)
        return d

    def augmented(self, v, cap):
        """Add to the design grid the sites of the dense grid worse than the design grid says (as the robust
        H-infinity loop adds its worst plants); whether any were added (``None``: H-inf fails)."""
        res = self._design(v, cap)
        if res is None:
            return None
        _, rise, over, rise_all, m = res
        bad = np.nonzero((rise_all > rise + 1e-6) | (m[:, 6] > over + 1e-6))[0]
        if bad.size:
            pick = np.unique([int(np.argmax(rise_all)), int(np.argmax(m[:, 6]))])
            pick = pick[np.isin(pick, bad)]
            self.obj.add_shots(self.vt[pick], self.vk[pick], self.va[pick])
            return True
        return False

    def run(self, v0, cap, n_runs, maxfev, progress):
        """`n_runs` Nelder-Mead runs from `v0`, each from the last's result, minimising worst M at rise `cap`."""
        v = v0
        for _ in range(n_runs):
            v, _ = _nelder_mead(lambda x: self.obj.penalised(x, "over", cap), v, maxfev, self.scale)
        if progress is not None:
            progress.update()
        return v

    def starts(self, reference_prefilter, extra_starts, n_starts, seed):
        """The reference, the extra starts and feasible random perturbations of the reference (seeded)."""
        v_ref = _encode(self.reference_pid, reference_prefilter)
        rng = np.random.default_rng(seed)
        starts = [v_ref] + [_encode(p, f) for p, f in extra_starts]
        for _ in range(200):
            if len(starts) >= n_starts + len(extra_starts):
                break
            v = v_ref + rng.standard_normal(v_ref.size) * self.scale * 2.0
            if self.obj.penalised(v, "over", np.inf) < 1e9:
                starts.append(v)
        return starts

    def first_design(self, starts, restarts, maxfev, progress):
        """The min-M design at the reference's worst rise: best of the starts, the design grid augmented and
        the search repeated from the best design (at most 4 times); ``(variables, design or None)``."""
        r_rise = self.r_rise
        best_v = None
        for _ in range(4):
            best_f = np.inf
            for v0 in ([best_v] if best_v is not None else []) + starts:
                v = self.run(v0, r_rise, restarts + 1, maxfev, progress)
                f = self.obj.penalised(v, "over", r_rise)
                if f < best_f:
                    best_v, best_f = v, f
            added = self.augmented(best_v, r_rise)
            if added is None or not added:
                break
            starts = []  # after augmenting, continue from the best design only
        best = self.verified(best_v, r_rise)
        if best is not None and not (best.worst_rise_ms <= r_rise * (1 + 1e-9)):
            best = None
        return best_v, best

    def trace_front(self, best_v, rise_caps, front_restarts, maxfev, progress):
        """The front by continuation in the rise cap from `best_v`, upwards then downwards."""
        r_rise = self.r_rise
        if rise_caps is None:
            rise_caps = [0.8 * r_rise, 0.9 * r_rise, 50.0, 60.0, 75.0, 90.0, 110.0, 140.0]
        up = sorted(c for c in rise_caps if c > r_rise)
        down = sorted((c for c in rise_caps if c < r_rise), reverse=True)
        for seq in (up, down):
            v = best_v
            for cap in seq:
                v = self.run(v, cap, front_restarts + 1, maxfev, progress)
                d = self.verified(v, cap)
                if progress is not None and d is not None:
                    progress.set_postfix_str(
                        f"rise cap {cap:.1f} ms: rise {d.worst_rise_ms:.1f} ms, M {d.worst_overshoot_pct:.2f} %"
                    )

    def front(self):
        """The non-dominated points verified (finite worst rise), by worst rise."""
        finite = sorted(
            (d for d in self.points if np.isfinite(d.worst_rise_ms)),
            key=lambda d: (d.worst_rise_ms, d.worst_overshoot_pct),
        )
        front, best_m = [], np.inf
        for d in finite:
            if d.worst_overshoot_pct < best_m - 1e-3:
                front.append(d)
                best_m = d.worst_overshoot_pct
        return front

    def info(self, t0):
        """The run's figures: evaluations, shots, seconds since `t0`, the raw points."""
        obj, obj0 = self.obj, self.obj0
        return {
            "evaluations": obj.evaluations + obj0.evaluations,
            "design_shots_added": int(obj.tau.size - obj0.tau.size),
            "seconds": time.perf_counter() - t0,
            "gamma_max": self.gamma_max,
            "design_shots": int(obj.tau.size),
            "verify_shots": int(self.vt.size),
            "runs": [
                {
                    "rise_cap_ms": d.m_cap,
                    "worst_rise_ms": d.worst_rise_ms,
                    "worst_overshoot_pct": d.worst_overshoot_pct,
                    "gamma": d.gamma,
                }
                for d in self.points
            ],
        }


def time_synthesis(
    uset: UncertaintySet,
    reference_pid: Pid,
    reference_prefilter: Prefilter = PAPER_PREFILTER,
    gamma_max: float | None = None,
    base=None,
    weights: Weights = PAPER_WEIGHTS,
    rise_caps=None,
    maxfev: int = 400,
    restarts: int = 2,
    n_starts: int = 3,
    front_restarts: int = 0,
    seed: int = 0,
    extra_starts=(),
    verify_grid=(41, 7),
    progress=None,
    **objective_kw,
):
    """Trace the worst-rise / worst-M trade-off and pick a design that dominates the reference.

    For each cap ``R`` on the worst rise, minimise the worst M subject to ``worst rise <= R`` (penalty;
    Nelder-Mead).  The first cap is the reference's own worst rise (that design is the one returned); larger
    caps are then solved by continuation from it (each previous design is feasible for the next, looser cap,
    so worst M can only improve along the front), and smaller caps by continuation downwards.  Every front
    point is re-evaluated on a dense verification grid of the band.

    Parameters
    ----------
    uset : UncertaintySet
    reference_pid, reference_prefilter
        The design to improve on (the paper's); also the first start.
    gamma_max : float, optional
        H-infinity bound (default: the reference's norm on the check set).
    rise_caps : sequence of float, optional
        Caps on worst rise, ms, besides the reference's (default 0.8 and 0.9 times it, and 50, 60, 75, 90,
        110, 140 ms).
    maxfev, restarts : int
        Nelder-Mead budget per run and restarts from its result (first design).
    n_starts : int
        Starts of the first design: the reference and ``n_starts - 1`` random perturbations of it (feasible
        ones, seeded by `seed`).
    front_restarts : int
        Restarts per front point (continuation makes one run usually enough).
    extra_starts : sequence of (Pid, Prefilter)
        Further starts of the first (reference-rise) design.
    verify_grid : (n_tau, n_kappa)
        Dense grid (with the design grid's aims) on which front points are re-evaluated.
    progress : tqdm-like, optional

    Returns
    -------
    best : TimeDesign
        Minimises worst M subject to worst rise <= the reference's (and the H-infinity check), figures on the
        verification grid; ``None`` if no design passes the H-infinity check.
    front : list of TimeDesign
        Non-dominated points (verification grid), by worst rise.
    reference : TimeDesign
        The reference on the design grid.
    info : dict
        Evaluations, seconds, the runs' raw points.
    """
    t0 = time.perf_counter()
    search = _TimeSearch(uset, reference_pid, reference_prefilter, gamma_max, base, weights, verify_grid, objective_kw)
    starts = search.starts(reference_prefilter, extra_starts, n_starts, seed)
    best_v, best = search.first_design(starts, restarts, maxfev, progress)
    search.trace_front(best_v, rise_caps, front_restarts, maxfev, progress)
    return best, search.front(), search.reference, search.info(t0)
