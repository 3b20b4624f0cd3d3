"""Robust tuning over the continuous uncertainty set, the way systune does it.

1. Tune on a small set of scenario plants (the band's corners and centre)
   by :func:`.optimize.minimise_peak` from several starts.
2. Search the continuous set for the plant that violates most: the norm of
   the tuned loop is evaluated in batch on a dense (tau, band offset) grid,
   and the highest points are refined by local optimisation (L-BFGS-B over
   ``(ln tau, s)``, the band offset ``s`` in [0, 1]; kappa follows from the
   band).
3. If that plant's norm exceeds the achieved gamma by more than `rel_tol`
   (1 %), add it (and the other violators found) to the scenarios and retune
   from the current PID; otherwise stop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from .errors import SynthesisError
from .family import LoopFamily
from .hinfnorm import default_grid
from .optimize import minimise_peak, random_starts
from .pid import Pid
from .uncertainty import UncertaintySet
from .weights import PAPER_WEIGHTS, Weights

__all__ = ["WorstCase", "RobustResult", "worst_case", "robust_synthesis"]


@dataclass
class WorstCase:
    """The plant of the set with the highest norm for a given PID.

    Attributes
    ----------
    gamma : float
        Its H-infinity norm (batched evaluation; ``inf`` if unstable).
    tau_ms, kappa, s : float
        Where it lies (``s``: normalised band offset).
    w_rad_per_sample : float
        Peak frequency.
    others : list of (tau_ms, kappa, gamma)
        Further local maxima found (highest first).
    """

    gamma: float
    tau_ms: float
    kappa: float
    s: float
    w_rad_per_sample: float
    others: list = field(default_factory=list)


def worst_case(
    pid: Pid,
    uset: UncertaintySet,
    weights: Weights = PAPER_WEIGHTS,
    channels: str = "d",
    disturbance: str = "output",
    n_tau: int = 60,
    n_kappa: int = 9,
    n_refine: int = 4,
    dead_time_us: float = 0.0,
) -> WorstCase:
    """Search the continuous uncertainty set for the plant with the highest norm.

    Parameters
    ----------
    pid : Pid
    uset : UncertaintySet
    n_tau, n_kappa : int
        The dense batched grid (log tau x band offset).
    n_refine : int
        Highest grid points refined by L-BFGS-B.
    dead_time_us : float
        The loop's dead time in the plant model (a fractional delay), us.
    """
    kw = dict(weights=weights, channels=channels, disturbance=disturbance, dead_time_us=dead_time_us)
    tau = np.geomspace(uset.tau_min_ms, uset.tau_max_ms, n_tau)
    s = np.linspace(0.0, 1.0, n_kappa)
    tt, ss = (a.ravel() for a in np.meshgrid(tau, s, indexing="ij"))
    fam = LoopFamily(tt, uset.kappa(tt, ss), **kw)
    g, w = fam.norms(pid)
    if not np.all(np.isfinite(g)):
        i = int(np.argmax(~np.isfinite(g)))
        return WorstCase(np.inf, float(tt[i]), float(fam.kappa[i]), float(ss[i]), float("nan"))
    # the highest grid point of each tau column-neighbourhood: plain top-n distinct starts
    order = np.argsort(-g)
    picks = []
    for i in order:
        if all(abs(np.log(tt[i] / tt[j])) > 0.15 or abs(ss[i] - ss[j]) > 0.3 for j in picks):
            picks.append(i)
        if len(picks) == n_refine:
            break
    lo_t, hi_t = np.log(uset.tau_min_ms), np.log(uset.tau_max_ms)

    def f(v):
        t_ms = np.exp(np.clip(v[0], lo_t, hi_t))
        sv = float(np.clip(v[1], 0.0, 1.0))
        fam1 = LoopFamily([t_ms], [uset.kappa(t_ms, sv)], **kw)
        val = fam1.norms(pid)[0][0]
        return -val if np.isfinite(val) else -1e12

    found = []
    for i in picks:
        res = minimize(
            f,
            [np.log(tt[i]), ss[i]],
            method="L-BFGS-B",
            bounds=[(lo_t, hi_t), (0.0, 1.0)],
            options={"maxiter": 60, "eps": 1e-7},
        )
        v = res.x if -res.fun >= g[i] else np.array([np.log(tt[i]), ss[i]])
        found.append((max(-res.fun, g[i]), float(np.exp(v[0])), float(v[1])))
    found.sort(key=lambda r: -r[0])
    uniq = []
    for r in found:
        if all(abs(np.log(r[1] / u[1])) > 1e-3 or abs(r[2] - u[2]) > 1e-3 for u in uniq):
            uniq.append(r)
    found = uniq
    gam, t_ms, sv = found[0]
    fam1 = LoopFamily([t_ms], [uset.kappa(t_ms, sv)], **kw)
    g1, w1 = fam1.norms(pid)
    return WorstCase(
        float(g1[0]),
        t_ms,
        float(uset.kappa(t_ms, sv)),
        sv,
        float(w1[0]),
        [(t, float(uset.kappa(t, s_)), float(v)) for v, t, s_ in found[1:]],
    )


@dataclass
class RobustResult:
    """Outcome of :func:`robust_synthesis`.

    Attributes
    ----------
    pid : Pid
    gamma : float
        Achieved worst-case norm over the scenarios.
    worst : WorstCase
        The worst plant of the continuous set for the final PID.
    scenarios : (tau_ms, kappa) arrays
        The final scenario set.
    iterations : int
        Tune / search rounds.
    history : list of dict
        Per round: scenarios, gamma, worst found, seconds.
    seconds : float
        Wall time.
    """

    pid: Pid
    gamma: float
    worst: WorstCase
    scenarios: tuple
    iterations: int
    history: list
    seconds: float


def _initial_scenarios(uset: UncertaintySet, initial: str):
    """The first scenario set ``(tau_ms, kappa)``: the band's corners and centre, or the centre alone."""
    tau, kap = uset.corners()
    if initial == "nominal":
        tau, kap = tau[-1:], kap[-1:]
    elif initial != "corners":
        raise ValueError(f"initial must be 'corners' or 'nominal', got {initial!r}")
    return tau, kap


def _tune_round(rnd: int, tau, kap, starts, uset: UncertaintySet, search_grid, kw: dict, upd, progress, history):
    """One round: tune on the scenarios from `starts`, then search the set for its worst plant; the round
    is appended to `history`.

    Returns the tuning's result and the worst case.
    """
    t_r = time.perf_counter()
    fam = LoopFamily(tau, kap, grid=default_grid(200), iterations=12, **kw)
    res = minimise_peak(fam, starts, progress=upd)
    pid, gamma = res.pid, res.gamma
    wc = worst_case(pid, uset, n_tau=search_grid[0], n_kappa=search_grid[1], **kw)
    history.append(
        {
            "round": rnd,
            "scenarios": int(tau.size),
            "gamma": gamma,
            "worst_gamma": wc.gamma,
            "worst_tau_ms": wc.tau_ms,
            "worst_kappa": wc.kappa,
            "seconds": time.perf_counter() - t_r,
            "pid": pid.describe(),
        }
    )
    if progress is not None and hasattr(progress, "set_postfix_str"):
        progress.set_postfix_str(
            f"round {rnd}: gamma {gamma:.4f}, worst plant "
            f"{wc.gamma:.4f} at tau {wc.tau_ms:.2f} ms, "
            f"kappa {wc.kappa:.3f}"
        )
    return res, wc


def _with_violators(tau, kap, wc: WorstCase, gamma: float, rel_tol: float):
    """The scenarios with the worst plant and the other local maxima above ``gamma (1 + rel_tol)`` added."""
    add_t = [wc.tau_ms] + [t for t, _, v in wc.others if v > gamma * (1.0 + rel_tol)]
    add_k = [wc.kappa] + [k for _, k, v in wc.others if v > gamma * (1.0 + rel_tol)]
    return np.r_[tau, add_t], np.r_[kap, add_k]


def robust_synthesis(
    uset: UncertaintySet,
    template: Pid,
    weights: Weights = PAPER_WEIGHTS,
    channels: str = "d",
    disturbance: str = "output",
    n_starts: int = 8,
    rel_tol: float = 0.01,
    max_rounds: int = 10,
    seed: int = 0,
    extra_starts=(),
    search_grid=(60, 9),
    initial: str = "corners",
    progress=None,
) -> RobustResult:
    """Tune a PID robustly over the uncertainty set.

    Parameters
    ----------
    uset : UncertaintySet
    template : Pid
        Gives the PID form and Ts (its gains are not used unless listed in `extra_starts`).
    n_starts : int
        Random stabilising starts of the first round.
    rel_tol : float
        Stop when no plant found exceeds gamma by more than this fraction.
    max_rounds : int
    seed : int
        Seed of the random starts.
    extra_starts : sequence of Pid
        Further starts (e.g. a previous design).
    search_grid : (int, int)
        ``(n_tau, n_kappa)`` of the worst-case search grid.
    initial : {"corners", "nominal"}
        First scenario set: the band's corners and centre, or the centre plant alone (the robust loop then
        finds the rest).
    progress : tqdm-like, optional
        Its ``update()`` is called per start and ``set_postfix_str`` per round.

    Raises
    ------
    SynthesisError
        If no stabilising start is found or the loop does not converge.
    """
    t0 = time.perf_counter()
    kw = dict(weights=weights, channels=channels, disturbance=disturbance)
    tau, kap = _initial_scenarios(uset, initial)
    rng = np.random.default_rng(seed)
    fam = LoopFamily(tau, kap, **kw)
    starts = random_starts(n_starts, rng, template, fam) + list(extra_starts)
    if not starts:
        raise SynthesisError("no random PID stabilises the band's corners")
    history = []
    pid = None
    upd = getattr(progress, "update", None)
    for rnd in range(1, max_rounds + 1):
        res, wc = _tune_round(rnd, tau, kap, starts, uset, search_grid, kw, upd, progress, history)
        pid, gamma = res.pid, res.gamma
        if wc.gamma <= gamma * (1.0 + rel_tol):
            return RobustResult(pid, gamma, wc, (tau, kap), rnd, history, time.perf_counter() - t0)
        tau, kap = _with_violators(tau, kap, wc, gamma, rel_tol)
        # retune from the current design and the best of the previous starts
        starts = [pid] + [p for p, _ in sorted(res.starts, key=lambda r: r[1])[1:3]]
    raise SynthesisError(
        f"robust loop did not converge in {max_rounds} rounds (gamma {gamma:.4f}, worst plant {wc.gamma:.4f})"
    )
