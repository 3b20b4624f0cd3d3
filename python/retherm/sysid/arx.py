"""Linear-regression estimators: ARX (least squares by QR), instrumental
variables, Steiglitz-McBride and Hannan-Rissanen noise models.

All functions work on stacks of records ``(N, T)`` (one row per data set)
and use the zero-initial-state convention of the package: samples before
the record are zero (:func:`arx_stack` also takes the others, ``"estimate"``
and ``"exclude"``).  They serve as estimators in their own right (ARX, IV)
and as starting points of the prediction-error search (:mod:`.pem`).
"""

from __future__ import annotations

import numpy as np

from .filtering import lfilter_batch, shift, stabilize
from .pem import jacobian, residuals
from .polynomial import Orders

__all__ = ["lstsq_qr", "arx_stack", "iv_stack", "steiglitz_mcbride_stack", "noise_model_stack"]


def lstsq_qr(Phi: np.ndarray, y: np.ndarray, rcond: float = 1e-10):
    """Least squares ``min ||y - Phi theta||`` for a stack, by QR.

    Parameters
    ----------
    Phi : ndarray, shape (N, T, p)
    y : ndarray, shape (N, T)
    rcond : float
        A set whose ``R`` has ``|R_ii| < rcond * max |R_ii|`` is rank
        deficient: its estimate is ``nan`` and ``ok`` is False.

    Returns
    -------
    theta : ndarray, shape (N, p)
    ok : ndarray of bool, shape (N,)
    """
    Q, R = np.linalg.qr(Phi)
    d = np.abs(np.einsum("npp->np", R))
    ok = np.all(np.isfinite(d), axis=1) & (d.min(axis=1) > rcond * d.max(axis=1))
    rhs = np.einsum("ntp,nt->np", Q, y)
    theta = np.full(rhs.shape, np.nan)
    if np.any(ok):
        theta[ok] = np.linalg.solve(R[ok], rhs[ok][..., None])[..., 0]
    return theta, ok


def arx_stack(Y: np.ndarray, U: np.ndarray, orders: Orders, ic: str = "zero"):
    """ARX (``nc = nd = nf = 0``) estimates of a stack by least squares.

    The regression is built from the PEM Jacobian, which for ARX does not
    depend on the parameters: ``e = y - Phi theta`` with
    ``Phi = [-y(t-1) .. -y(t-na), u(t-nk) .. u(t-nk-nb+1)]`` (and impulse
    columns for ``ic="estimate"``; for ``ic="exclude"`` only the rows from
    ``t = max(na, nb + nk - 1)`` on, as MATLAB's ``arx``), so the
    least-squares solution is the prediction-error estimate.

    Returns
    -------
    theta : ndarray, shape (N, p)
    ok : ndarray of bool, shape (N,)
        False where the regression is rank deficient (no excitation).
    """
    if orders.nc or orders.nd or orders.nf:
        raise ValueError("arx_stack needs nc = nd = nf = 0")
    n_p, n_r = orders.ic_sizes(ic)
    zero = np.zeros((Y.shape[0], orders.n_params + n_p + n_r))
    e0, cache = residuals(zero, Y, U, orders, ic)
    Phi = -jacobian(zero, cache, orders, ic)
    return lstsq_qr(Phi, e0)


def iv_stack(Y: np.ndarray, U: np.ndarray, orders: Orders, iterations: int = 2):
    """Instrumental-variable estimates of ``A y = B u(t-nk) + v``.

    Instruments are the noise-free outputs ``x = B/A u`` of the previous
    estimate (the first from ARX), which are uncorrelated with any noise
    ``v``; so the estimate of ``A, B`` is consistent for coloured noise.

    Returns
    -------
    theta : ndarray, shape (N, na + nb)
    ok : ndarray of bool, shape (N,)
    """
    o = Orders(na=orders.na, nb=orders.nb, nk=orders.nk)
    theta, ok = arx_stack(Y, U, o)
    n_sets = Y.shape[0]
    us = shift(U[:, None, :], o.nk)[:, 0]
    y_cols = [-shift(Y, k) for k in range(1, o.na + 1)]
    u_cols = [shift(us, k) for k in range(o.nb)]
    Phi = np.stack(y_cols + u_cols, axis=-1)
    for _ in range(iterations):
        safe = np.where(ok[:, None], theta, 0.0)
        A = stabilize(np.hstack([np.ones((n_sets, 1)), safe[:, : o.na]]))
        x = lfilter_batch(safe[:, o.na :], A, us[:, None])[:, 0]
        Z = np.stack([-shift(x, k) for k in range(1, o.na + 1)] + u_cols, axis=-1)
        M = np.einsum("ntp,ntq->npq", Z, Phi)
        rhs = np.einsum("ntp,nt->np", Z, Y)
        cond_ok = np.linalg.cond(M) < 1e12
        ok = ok & cond_ok
        if np.any(ok):
            theta[ok] = np.linalg.solve(M[ok], rhs[ok][..., None])[..., 0]
    return theta, ok


def steiglitz_mcbride_stack(Y: np.ndarray, U: np.ndarray, nb: int, nf: int, nk: int, iterations: int = 6):
    """Steiglitz-McBride estimates of the output-error model ``y = B/F u(t-nk)``.

    Starts from ARX (``na = nf``) and repeats least squares on the records
    prefiltered by ``1/F`` of the previous iterate, whose fixed point is the
    output-error solution for white measurement noise.  ``F`` is kept stable
    by reflecting roots.

    Returns
    -------
    B : ndarray, shape (N, nb)
    F : ndarray, shape (N, nf + 1)
    ok : ndarray of bool, shape (N,)
    """
    o = Orders(na=nf, nb=nb, nk=nk)
    theta, ok = arx_stack(Y, U, o)
    n_sets = Y.shape[0]
    theta = np.where(ok[:, None], theta, 0.0)
    F = stabilize(np.hstack([np.ones((n_sets, 1)), theta[:, :nf]]))
    B = theta[:, nf:]
    one = np.ones((n_sets, 1))
    for _ in range(iterations):
        yf = lfilter_batch(one, F, Y[:, None])[:, 0]
        uf = lfilter_batch(one, F, U[:, None])[:, 0]
        th, ok_i = arx_stack(yf, uf, o)
        upd = ok & ok_i
        if not np.any(upd):
            break
        F[upd] = stabilize(np.hstack([np.ones((int(upd.sum()), 1)), th[upd, :nf]]))
        B[upd] = th[upd, nf:]
    return B, F, ok


def noise_model_stack(V: np.ndarray, nc: int, nd: int, ar_order: int | None = None):
    """Hannan-Rissanen estimate of an ARMA noise model ``v = C/D e``.

    A long AR model (order ``ar_order``, default ``min(10, T // 5)``) gives
    innovation estimates ``e_hat``; least squares of
    ``v(t) = -d_1 v(t-1) - ... + c_1 e_hat(t-1) + ... + e(t)`` then gives
    ``C`` and ``D``, both made stable by reflection.

    Returns
    -------
    C : ndarray, shape (N, nc + 1)
    D : ndarray, shape (N, nd + 1)
    """
    n_sets, n_t = V.shape
    one = np.ones((n_sets, 1))
    C = np.hstack([one, np.zeros((n_sets, nc))])
    D = np.hstack([one, np.zeros((n_sets, nd))])
    if nc + nd == 0:
        return C, D
    if nc:
        L = ar_order or max(nc + nd, min(10, n_t // 5))
        Phi = np.stack([-shift(V, k) for k in range(1, L + 1)], axis=-1)
        ar, ok = lstsq_qr(Phi, V)
        ar = np.where(ok[:, None], ar, 0.0)
        e_hat = V - np.einsum("ntp,np->nt", Phi, ar)
    cols = [-shift(V, k) for k in range(1, nd + 1)]
    if nc:
        cols += [shift(e_hat, k) for k in range(1, nc + 1)]
    th, ok = lstsq_qr(np.stack(cols, axis=-1), V)
    th = np.where(ok[:, None], th, 0.0)
    D = stabilize(np.hstack([one, th[:, :nd]]), margin=1e-2)
    C = stabilize(np.hstack([one, th[:, nd:]]), margin=1e-2)
    return C, D
