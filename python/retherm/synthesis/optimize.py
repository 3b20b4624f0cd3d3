"""Minimise the largest peak gain over scenario plants: SLSQP on the epigraph form.

The problem ``min_x max_i ||T_i(x)||_inf`` is nonsmooth: the maximum over
scenarios and over frequency switches between peaks.  It is solved as
``min_{x, t} t`` subject to ``t >= sigma_ij(x)`` for every scenario ``i``
and each of its ``n_peaks`` highest local peaks ``j`` (each tracked peak is
a smooth function of ``x`` while it stays simple; its gradient is the
singular-vector formula of :mod:`.family`), and to the closed-loop spectral
radius ``rho_i(x) <= 1 - margin`` (so that no step leaves the stable set,
where the norm is undefined).  That is sequential quadratic programming on
the epigraph, with exact constraint gradients; it is run from several
starts, and the best stationary point is kept.

Variables: ``x = [ln Kp, ln(Ti / Ts), Td / Ts]`` (the scale of each
parameter), mapped to the engine's ``(Kp, Ti, Td)``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from .family import LoopFamily
from .pid import Pid

__all__ = ["MinimaxResult", "to_vars", "from_vars", "minimise_peak", "random_starts"]


#: box on the variables [ln Kp, ln(Ti/Ts), Td/Ts] (and none on the epigraph variable)
_BOUNDS = [(np.log(1e-2), np.log(1e2)), (np.log(0.05), np.log(1e4)), (-5.0, 5.0), (None, None)]


def to_vars(pid: Pid) -> np.ndarray:
    """Optimisation variables of a PID."""
    return np.array([np.log(pid.kp_mw_per_c), np.log(pid.ti_s / pid.ts_s), pid.td_s / pid.ts_s])


def from_vars(x, template: Pid) -> Pid:
    """The PID of variables `x` (form and Ts from `template`)."""
    ts = template.ts_s
    return template.with_params([np.exp(x[0]), ts * np.exp(x[1]), ts * x[2]])


def _dparams_dvars(pid: Pid) -> np.ndarray:
    return np.array([pid.kp_mw_per_c, pid.ti_s, pid.ts_s])


@dataclass
class MinimaxResult:
    """Outcome of :func:`minimise_peak`.

    Attributes
    ----------
    pid : Pid
        The best PID found.
    gamma : float
        Its largest peak gain over the scenarios (batched evaluation).
    worst : int
        Index of the scenario that attains it.
    starts : list of (Pid, float)
        The result of every start (PID, gamma).
    evaluations : int
        Batched family evaluations used.
    """

    pid: Pid
    gamma: float
    worst: int
    starts: list = field(default_factory=list)
    evaluations: int = 0


class _Problem:
    def __init__(self, family: LoopFamily, template: Pid, n_peaks: int, radius_max: float):
        self.family, self.template = family, template
        self.n_peaks, self.radius_max = n_peaks, radius_max
        self._key = None
        self.evaluations = 0

    def eval(self, x):
        key = tuple(np.round(x, 15))
        if key != self._key:
            pid = from_vars(x, self.template)
            vals, freqs = self.family.peaks(pid, n_peaks=self.n_peaks)
            finite = np.isfinite(vals)
            grad = self.family.gradient(pid, freqs) * _dparams_dvars(pid)
            big = 1e3 * (1.0 + np.max(vals[finite])) if finite.any() else 1e6
            vals = np.where(finite, vals, big)
            grad = np.where(finite[..., None], grad, 0.0)
            # spectral radius and its gradient (central differences: 4x4 eigenproblems)
            rho = self.family.spectral_radius(pid)
            drho = np.empty((rho.size, 3))
            for j in range(3):
                h = np.zeros(3)
                h[j] = 1e-7
                drho[:, j] = (
                    self.family.spectral_radius(from_vars(x + h, self.template))
                    - self.family.spectral_radius(from_vars(x - h, self.template))
                ) / 2e-7
            self._key, self._cache = key, (vals, grad, rho, drho)
            self.evaluations += 1
        return self._cache

    # SLSQP callbacks on y = [x, t]
    def cons(self, y):
        vals, _, rho, _ = self.eval(y[:3])
        return np.r_[y[3] - vals.ravel(), self.radius_max - rho]

    def cons_jac(self, y):
        vals, grad, _, drho = self.eval(y[:3])
        g = np.concatenate([-grad.reshape(-1, 3), -drho], axis=0)
        t = np.r_[np.ones(vals.size), np.zeros(drho.shape[0])]
        return np.c_[g, t]


def random_starts(n: int, rng: np.random.Generator, template: Pid, family: LoopFamily, max_tries: int = 2000):
    """Up to `n` random PIDs that stabilise every scenario of `family`.

    Sampled log-uniformly in Kp in [0.3, 10] mW/degC and Ti/Ts in [1, 50],
    uniformly in Td/Ts in [-0.9, 0.5].
    """
    out = []
    for _ in range(max_tries):
        x = np.array([rng.uniform(np.log(0.3), np.log(10.0)), rng.uniform(0.0, np.log(50.0)), rng.uniform(-0.9, 0.5)])
        pid = from_vars(x, template)
        if np.all(family.spectral_radius(pid) < 0.995):
            out.append(pid)
            if len(out) == n:
                break
    return out


def minimise_peak(
    family: LoopFamily,
    starts,
    n_peaks: int = 3,
    radius_max: float = 0.999,
    maxiter: int = 200,
    ftol: float = 1e-10,
    progress=None,
) -> MinimaxResult:
    """Minimise ``max_i ||T_i||_inf`` over the PID parameters from several starts.

    Parameters
    ----------
    family : LoopFamily
        The scenario plants (the PID form is the starts').
    starts : sequence of Pid
        Stabilising initial PIDs.
    n_peaks : int
        Local peaks per scenario in the epigraph constraints.
    radius_max : float
        Bound on the closed-loop spectral radius.
    maxiter, ftol : SLSQP options.
    progress : callable, optional
        Called with no argument after each start (e.g. a tqdm ``update``).

    Returns
    -------
    MinimaxResult
    """
    if not starts:
        raise ValueError("minimise_peak needs at least one start")
    best, results, evals = None, [], 0
    for pid0 in starts:
        prob = _Problem(family, pid0, n_peaks, radius_max)
        x0 = to_vars(pid0)
        vals0, *_ = prob.eval(x0)
        y0 = np.r_[x0, np.max(vals0)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = minimize(
                lambda y: y[3],
                y0,
                jac=lambda y: np.r_[0.0, 0.0, 0.0, 1.0],
                method="SLSQP",
                bounds=_BOUNDS,
                constraints=[{"type": "ineq", "fun": prob.cons, "jac": prob.cons_jac}],
                options={"maxiter": maxiter, "ftol": ftol},
            )
        # the achieved value is the true max at the final x (not the epigraph variable)
        cand = [x0, res.x[:3]]
        for x in cand:
            pid = from_vars(x, pid0)
            vals, _ = family.peaks(pid, n_peaks=1)
            g = float(np.max(vals[:, 0]))
            if best is None or g < best[1]:
                best = (pid, g, int(np.argmax(vals[:, 0])))
        results.append(
            (from_vars(res.x[:3], pid0), float(np.max(family.peaks(from_vars(res.x[:3], pid0), n_peaks=1)[0])))
        )
        evals += prob.evaluations
        if progress is not None:
            progress()
    return MinimaxResult(best[0], best[1], best[2], results, evals)
