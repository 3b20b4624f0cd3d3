"""Prediction-error minimisation for polynomial models, many data sets at once.

For ``A y = B/F u(t-nk) + C/D e`` the prediction error is

    e(t) = D/C [ A y(t) - w(t) ],       w = B/F u(t - nk),

and the estimate minimises ``V = 1/2 sum e(t)^2``.  With ``v = A y - w`` its
derivatives are filtered signals (Ljung 1999, Sec. 10.3):

=========  ===========================================
parameter  d e(t) / d parameter
=========  ===========================================
a_k        ``D/C  y(t-k)``
b_k        ``-D/(C F)  u(t-nk-k)``
c_k        ``-1/C  e(t-k)``
d_k        ``1/C  v(t-k)``
f_k        ``D/(C F)  w(t-k)``
=========  ===========================================

so one Jacobian costs three filterings (by ``D/C``, ``D/(CF)`` and ``1/C``)
whose shifted copies give all columns.

Initial conditions.  ``ic="zero"`` takes every filter state as zero at the
first sample (the retina records start after 10 ms at zero power, so this is
exact for them).  ``ic="estimate"`` adds the free responses as parameters:
since the input is zero before the record (laser off) the initial state only
acts through two impulse responses,

    w = (B u(t-nk) + P delta) / F,    e = (D v + R delta) / C,

with ``P`` of ``nf`` and ``R`` of ``max(na + nd, nc)`` coefficients (the
presample of ``A y`` and the state of the noise model).  Their Jacobian
columns are ``-D/(CF) delta(t-k)`` and ``1/C delta(t-k)``.  For ARX this is
exactly "leave the first ``na`` residuals free".  ``ic="exclude"`` (ARX only,
:func:`retherm.sysid.estimate.fit_stack` checks) is the classic regression
of MATLAB's and Octave's ``arx``: nothing is assumed before the record, not
even the input, and the criterion starts at sample ``n0 = max(na, nb + nk -
1)``, the first with a full regressor; the first ``n0`` prediction errors and
their Jacobian rows are zero (for ARX the later ones do not depend on the
presample).

Minimisation is Levenberg-Marquardt with Marquardt's diagonal scaling, run
for every data set of the stack at once but with each set's own damping,
acceptance and stopping, so a set's estimate does not depend on the others
in the stack.  A step that would make ``F``, ``C`` or ``D`` unstable (roots
of modulus >= 1) is rejected like a step that raises the cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .filtering import lfilter_batch, max_root_modulus, polymul_batch, shift
from .polynomial import Orders

__all__ = ["PemOptions", "unpack", "residuals", "jacobian", "levenberg_marquardt"]

STABILITY_LIMIT = 1.0 - 1e-7


@dataclass(frozen=True)
class PemOptions:
    """Stopping rules and damping of the Levenberg-Marquardt search.

    Attributes
    ----------
    max_iter : int
        Maximum number of accepted or attempted outer iterations.
    tol_cost : float
        Stop when an accepted step lowers the cost by less than
        ``tol_cost * V`` *and* changes no parameter by more than
        ``tol_step * (|theta| + tol_step)``.
    tol_step : float
        See ``tol_cost``; a step below ``1e-4 * tol_step`` alone also stops.
    lambda0 : float
        Initial damping (relative to the diagonal of ``J^T J``).
    max_lambda : float
        Give up improving (converged to machine precision) above this damping.
    tol_decrement : float
        Also stop when the undamped Gauss-Newton step is statistically
        negligible: ``g^T H^-1 g <= tol_decrement * sigma^2`` with
        ``sigma^2 = 2 V / (T - p)``, i.e. the step is below
        ``sqrt(tol_decrement)`` standard errors of the estimate.
    """

    max_iter: int = 100
    tol_cost: float = 1e-10
    tol_step: float = 1e-7
    lambda0: float = 1e-3
    max_lambda: float = 1e10
    tol_decrement: float = 1e-8


def unpack(theta: np.ndarray, orders: Orders, ic: str):
    """Split a stack of parameter vectors into polynomials.

    Returns
    -------
    A, B, C, D, F, P, R : ndarray
        ``(N, n+1)`` monic ``A C D F``, ``(N, nb)`` ``B`` and the
        initial-state coefficients ``P (N, n_p)``, ``R (N, n_r)``.
    """
    n = theta.shape[0]
    one = np.ones((n, 1))
    s = orders.slices()
    A = np.hstack([one, theta[:, s["a"]]])
    B = theta[:, s["b"]]
    C = np.hstack([one, theta[:, s["c"]]])
    D = np.hstack([one, theta[:, s["d"]]])
    F = np.hstack([one, theta[:, s["f"]]])
    n_p, n_r = orders.ic_sizes(ic)
    i0 = orders.n_params
    P = theta[:, i0 : i0 + n_p]
    R = theta[:, i0 + n_p : i0 + n_p + n_r]
    return A, B, C, D, F, P, R


def _impulse(n_sets: int, n_t: int) -> np.ndarray:
    d = np.zeros((n_sets, 1, n_t))
    d[:, 0, 0] = 1.0
    return d


def residuals(theta: np.ndarray, Y: np.ndarray, U: np.ndarray, orders: Orders, ic: str):
    """Prediction errors of a stack of models on a stack of records.

    Parameters
    ----------
    theta : ndarray, shape (N, p)
        Packed parameters ``[a, b, c, d, f, P, R]``.
    Y, U : ndarray, shape (N, T)
        Outputs and inputs.
    orders : Orders
    ic : {"zero", "estimate", "exclude"}

    Returns
    -------
    e : ndarray, shape (N, T)
        Prediction errors.
    cache : dict
        Intermediate signals reused by :func:`jacobian`.
    """
    n_sets, n_t = Y.shape
    A, B, C, D, F, P, R = unpack(theta, orders, ic)
    y = Y[:, None, :]
    us = shift(U[:, None, :], orders.nk)
    one = np.ones((n_sets, 1))
    ya = lfilter_batch(A, one, y) if orders.na else y
    x = lfilter_batch(B, one, us)
    if P.shape[1]:
        x = x + lfilter_batch(P, one, _impulse(n_sets, n_t))
    w = lfilter_batch(one, F, x) if orders.nf else x
    v = ya - w
    z = lfilter_batch(D, one, v) if orders.nd else v
    if R.shape[1]:
        z = z + lfilter_batch(R, one, _impulse(n_sets, n_t))
    e = lfilter_batch(one, C, z) if orders.nc else z
    e = e[:, 0]
    if ic == "exclude":
        e = e.copy()
        e[:, : orders.n_excluded] = 0.0
    return e, {"y": y, "us": us, "w": w, "v": v, "e": e[:, None], "A": A, "C": C, "D": D, "F": F}


def jacobian(theta: np.ndarray, cache: dict, orders: Orders, ic: str) -> np.ndarray:
    """Jacobian ``d e(t) / d theta`` of :func:`residuals`, shape ``(N, T, p)``."""
    n_sets, _, n_t = cache["y"].shape
    n_p, n_r = orders.ic_sizes(ic)
    C, D, F = cache["C"], cache["D"], cache["F"]
    one = np.ones((n_sets, 1))
    cols: list[np.ndarray] = []
    if orders.na:
        gy = lfilter_batch(D, C, cache["y"])[:, 0]
        cols += [shift(gy, k) for k in range(1, orders.na + 1)]
    need_g = orders.nb + orders.nf + n_p
    if need_g:
        sig = [cache["us"], cache["w"]]
        if n_p:
            sig.append(_impulse(n_sets, n_t))
        g = lfilter_batch(D, polymul_batch(C, F), np.concatenate(sig, axis=1))
        gu, gw = g[:, 0], g[:, 1]
    cols_b = [-shift(gu, k) for k in range(orders.nb)]
    cols_f = [shift(gw, k) for k in range(1, orders.nf + 1)]
    cols_p = [-shift(g[:, 2], k) for k in range(n_p)] if n_p else []
    cols_c: list[np.ndarray] = []
    cols_d: list[np.ndarray] = []
    cols_r: list[np.ndarray] = []
    if orders.nc + orders.nd + n_r:
        sig = [cache["e"], cache["v"]]
        if n_r:
            sig.append(_impulse(n_sets, n_t))
        h = lfilter_batch(one, C, np.concatenate(sig, axis=1))
        cols_c = [-shift(h[:, 0], k) for k in range(1, orders.nc + 1)]
        cols_d = [shift(h[:, 1], k) for k in range(1, orders.nd + 1)]
        cols_r = [shift(h[:, 2], k) for k in range(n_r)] if n_r else []
    cols += cols_b + cols_c + cols_d + cols_f + cols_p + cols_r
    J = np.stack(cols, axis=-1)
    if ic == "exclude":
        J[:, : orders.n_excluded, :] = 0.0
    return J


def _stable(theta: np.ndarray, orders: Orders, ic: str) -> np.ndarray:
    _, _, C, D, F, _, _ = unpack(theta, orders, ic)
    ok = np.all(np.isfinite(theta), axis=1)
    for poly, n in ((F, orders.nf), (C, orders.nc), (D, orders.nd)):
        if n:
            with np.errstate(invalid="ignore"):
                ok &= max_root_modulus(np.where(np.isfinite(poly), poly, 0.0)) < STABILITY_LIMIT
    return ok


def _solve(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve stacked ``H x = g``; singular systems fall back to least squares."""
    try:
        return np.linalg.solve(H, g[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.empty_like(g)
        for i in range(H.shape[0]):
            out[i] = np.linalg.lstsq(H[i], g[i], rcond=None)[0]
        return out


@dataclass
class _SearchState:
    """Per-set state of the Levenberg-Marquardt search, arrays over the stack updated in place."""

    theta: np.ndarray
    cost: np.ndarray
    scale: np.ndarray  # 1/2 sum y^2 (+ tiny): a cost this much smaller is zero
    lam: np.ndarray  # damping
    nu: np.ndarray  # damping growth on a rejected step
    iters: np.ndarray
    converged: np.ndarray
    active: np.ndarray


def _start_state(theta0, Y, U, orders: Orders, ic: str, options: PemOptions) -> _SearchState:
    """The state at `theta0`: its cost, the initial damping, every set active."""
    theta = np.array(theta0, dtype=float, copy=True)
    n_sets, n_par = theta.shape
    e, _ = residuals(theta, Y, U, orders, ic)
    cost = 0.5 * np.einsum("nt,nt->n", e, e)
    scale = 0.5 * np.einsum("nt,nt->n", Y, Y) + 1e-300
    lam = np.full(n_sets, options.lambda0)
    nu = np.full(n_sets, 2.0)
    iters = np.zeros(n_sets, dtype=int)
    converged = np.zeros(n_sets, dtype=bool)
    active = np.ones(n_sets, dtype=bool)
    return _SearchState(theta, cost, scale, lam, nu, iters, converged, active)


def _normal_equations(st: _SearchState, idx, Y, U, orders: Orders, ic: str):
    """Gradient ``g``, Gauss-Newton Hessian ``H`` and Marquardt's scaling (its regularised diagonal) of
    the sets `idx`."""
    e_i, cache = residuals(st.theta[idx], Y[idx], U[idx], orders, ic)
    J = jacobian(st.theta[idx], cache, orders, ic)
    g = np.einsum("ntp,nt->np", J, e_i)
    H = np.einsum("ntp,ntq->npq", J, J)
    dg = np.einsum("npp->np", H)
    dg = dg + 1e-12 * dg.max(axis=1, keepdims=True) + 1e-300
    return g, H, dg


def _stop_negligible(st: _SearchState, idx, g, H, dg, n_t: int, options: PemOptions) -> np.ndarray:
    """Stop (converged) the sets whose undamped step is statistically negligible; which of `idx` they are."""
    n_par = st.theta.shape[1]
    Hr = H.copy()
    Hr[:, np.arange(n_par), np.arange(n_par)] += 1e-12 * dg
    dec = np.einsum("np,np->n", g, _solve(Hr, g))
    sigma2 = 2.0 * st.cost[idx] / max(n_t - n_par, 1)
    small = dec <= options.tol_decrement * sigma2
    if np.any(small):
        st.converged[idx[small]] = True
        st.active[idx[small]] = False
    return small


def _accept(st: _SearchState, acc, step, trial, c_trial, g, dg, options: PemOptions) -> None:
    """Take the accepted steps of the sets `acc`: new parameters and cost, damping by the gain ratio, and
    stop the sets whose cost and step have become negligible."""
    dcost = st.cost[acc] - c_trial
    # gain ratio of actual to predicted reduction (Nielsen 1999)
    pred = 0.5 * np.einsum("np,np->n", step, st.lam[acc, None] * dg * step - g)
    rho = dcost / np.maximum(pred, 1e-300)
    rel = np.max(np.abs(step) / (np.abs(st.theta[acc]) + options.tol_step), axis=1)
    st.theta[acc] = trial
    st.cost[acc] = c_trial
    st.lam[acc] = np.maximum(st.lam[acc] * np.maximum(1.0 / 3.0, 1.0 - (2.0 * np.minimum(rho, 1.0) - 1.0) ** 3), 1e-12)
    st.nu[acc] = 2.0
    done = ((dcost <= options.tol_cost * (st.cost[acc] + dcost)) & (rel <= options.tol_step)) | (
        rel <= 1e-4 * options.tol_step
    )
    done |= st.cost[acc] <= 1e-28 * st.scale[acc]
    st.converged[acc[done]] = True
    st.active[acc[done]] = False


def _reject(st: _SearchState, rej, options: PemOptions) -> np.ndarray:
    """Raise the damping of the sets `rej`; stop those beyond ``max_lambda`` (which of `rej` they are)."""
    st.lam[rej] *= st.nu[rej]
    st.nu[rej] *= 2.0
    stuck = st.lam[rej] > options.max_lambda
    st.converged[rej[stuck]] = True
    st.active[rej[stuck]] = False
    return stuck


def _damped_step(st: _SearchState, idx, pend, g, H, dg, Y, U, orders: Orders, ic: str, options: PemOptions):
    """One damped step of the sets ``idx[pend]``, accepted where stable and not raising the cost; the
    positions in `idx` still to be retried with more damping."""
    n_par = st.theta.shape[1]
    sets = idx[pend]
    Hd = H[pend].copy()
    Hd[:, np.arange(n_par), np.arange(n_par)] += st.lam[sets, None] * dg[pend]
    step = -_solve(Hd, g[pend])
    trial = st.theta[sets] + step
    ok = _stable(trial, orders, ic)
    with np.errstate(all="ignore"):
        e_t, _ = residuals(np.where(ok[:, None], trial, st.theta[sets]), Y[sets], U[sets], orders, ic)
        c_t = 0.5 * np.einsum("nt,nt->n", e_t, e_t)
    ok &= np.isfinite(c_t) & (c_t <= st.cost[sets])
    acc, rej = sets[ok], sets[~ok]
    if acc.size:
        _accept(st, acc, step[ok], trial[ok], c_t[ok], g[pend[ok]], dg[pend[ok]], options)
    stuck = np.zeros(rej.size, dtype=bool)
    if rej.size:
        stuck = _reject(st, rej, options)
    return pend[~ok][~stuck]


def levenberg_marquardt(
    theta0: np.ndarray,
    Y: np.ndarray,
    U: np.ndarray,
    orders: Orders,
    ic: str,
    options: PemOptions | None = None,
):
    """Minimise ``1/2 sum e^2`` for every data set of a stack.

    Parameters
    ----------
    theta0 : ndarray, shape (N, p)
        Initial parameters; ``F C D`` must be stable.
    Y, U : ndarray, shape (N, T)
    orders : Orders
    ic : {"zero", "estimate"}
    options : PemOptions, optional

    Returns
    -------
    theta : ndarray, shape (N, p)
    cost : ndarray, shape (N,)
        ``1/2 sum e^2`` at ``theta``.
    iterations : ndarray of int, shape (N,)
    converged : ndarray of bool, shape (N,)
    """
    options = options or PemOptions()
    st = _start_state(theta0, Y, U, orders, ic, options)
    for _ in range(options.max_iter):
        idx = np.flatnonzero(st.active)
        if idx.size == 0:
            break
        st.iters[idx] += 1
        g, H, dg = _normal_equations(st, idx, Y, U, orders, ic)
        small = _stop_negligible(st, idx, g, H, dg, Y.shape[1], options)
        pend = np.flatnonzero(~small)
        while pend.size:
            pend = _damped_step(st, idx, pend, g, H, dg, Y, U, orders, ic, options)
    return st.theta, st.cost, st.iters, st.converged
