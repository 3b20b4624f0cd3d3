"""Single-data-set and stacked estimation: ``fit`` and ``fit_stack``.

Both go through the same code: :func:`fit` is :func:`fit_stack` with a stack
of one.  The start of the prediction-error search is

* ARX: least squares (QR) - the final estimate;
* OE:  ARX with ``na = nf`` -> Steiglitz-McBride -> PEM;
* BJ:  the OE estimate -> Hannan-Rissanen noise model on its residual -> PEM;
* ARMAX: ARX -> Hannan-Rissanen MA model of the ARX residual -> PEM;

with every ``F C D`` reflected into the unit circle before the search.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .arx import arx_stack, noise_model_stack, steiglitz_mcbride_stack
from .errors import IdentificationError
from .filtering import lfilter_batch, polymul_batch, shift, stabilize
from .pem import PemOptions, jacobian, levenberg_marquardt, residuals, unpack
from .polynomial import Orders, PolynomialModel, best_fit_rate, make_orders, physical_parameters

__all__ = ["fit", "fit_stack", "validate_record", "check_ic", "DEFAULT_MAX_TAU_REL_STD", "IC_CHOICES"]

#: a tau whose relative standard deviation exceeds this is "poorly determined"
DEFAULT_MAX_TAU_REL_STD = 0.3
IC_CHOICES = ("zero", "estimate", "exclude")


def check_ic(ic: str, orders: Orders, structure: str) -> None:
    """Raise ValueError for an unknown `ic`, or ``"exclude"`` with a noise or
    output-error model (the classic regression convention is ARX's)."""
    if ic not in IC_CHOICES:
        raise ValueError(f"ic must be one of {IC_CHOICES}, got {ic!r}")
    if ic == "exclude" and orders.nc + orders.nd + orders.nf:
        raise ValueError(
            f"ic='exclude' (the regression of MATLAB's arx) is for ARX; {structure} with {orders} needs"
            " 'zero' or 'estimate'"
        )


def validate_record(y, u, name: str = "data", min_samples: int = 10):
    """Check one input/output record and return it as float arrays.

    Raises
    ------
    IdentificationError
        With a message that starts with ``name`` and says what is wrong:
        mismatched lengths, too short, non-finite values, constant or zero
        input (no excitation), constant output.
    """
    y = np.asarray(y, dtype=float)
    u = np.asarray(u, dtype=float)
    if y.ndim != 1 or u.ndim != 1:
        raise IdentificationError(f"{name}: y and u must be 1-D (got shapes {y.shape}, {u.shape})")
    if y.size != u.size:
        raise IdentificationError(f"{name}: mismatched lengths, {y.size} output vs {u.size} input samples")
    if y.size < min_samples:
        raise IdentificationError(f"{name}: too short, {y.size} samples (this model needs at least {min_samples})")
    for label, arr in (("output", y), ("input", u)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise IdentificationError(
                f"{name}: {bad.size} non-finite {label} value(s) (NaN/inf), first at sample {bad[0]}"
            )
    if np.all(u == 0):
        raise IdentificationError(f"{name}: no excitation, the input power is zero throughout")
    if np.ptp(u) == 0:
        raise IdentificationError(
            f"{name}: input power is constant ({u[0]:g}) over the whole record, no step to identify from"
        )
    if np.ptp(y) == 0:
        raise IdentificationError(f"{name}: output is constant ({y[0]:g}), nothing to identify")
    return y, u


def _min_samples(orders: Orders, ic: str) -> int:
    n_p, n_r = orders.ic_sizes(ic)
    n = orders.n_params + n_p + n_r
    lag = max(orders.na, orders.nb + orders.nk - 1, orders.nc, orders.nd, orders.nf)
    return max(20, 3 * n + lag)


def _initial(Y, U, orders: Orders, ic: str, options: PemOptions):
    """Starting parameters (stable ``F C D``) and a per-set ok flag."""
    n_sets = Y.shape[0]
    one = np.ones((n_sets, 1))
    n_p, n_r = orders.ic_sizes(ic)
    if orders.nf == 0:
        th, ok = arx_stack(Y, U, Orders(na=orders.na, nb=orders.nb, nk=orders.nk))
        th = np.where(ok[:, None], th, 0.0)
        A = np.hstack([one, th[:, : orders.na]])
        B = th[:, orders.na :]
        F = one
    else:
        B, F, ok = steiglitz_mcbride_stack(Y, U, orders.nb, orders.nf, orders.nk)
        if orders.na:
            th, ok_a = arx_stack(Y, U, Orders(na=orders.na, nb=orders.nb, nk=orders.nk))
            ok &= ok_a
            A = np.hstack([one, np.where(ok_a[:, None], th[:, : orders.na], 0.0)])
            B = np.where(ok_a[:, None], th[:, orders.na :], B)
            F = np.hstack([one, np.zeros((n_sets, orders.nf))])
        else:
            A = one
        if orders.nc + orders.nd:
            # BJ: refine the plant by output error first
            oe = Orders(na=orders.na, nb=orders.nb, nf=orders.nf, nk=orders.nk)
            p0, _ = oe.ic_sizes(ic)
            th0 = np.hstack([A[:, 1:], B, F[:, 1:], np.zeros((n_sets, p0 + oe.ic_sizes(ic)[1]))])
            th0, _, _, _ = levenberg_marquardt(th0, Y, U, oe, ic, options)
            A_, B, _, _, F, _, _ = unpack(th0, oe, ic)
            A = A_
    C = np.hstack([one, np.zeros((n_sets, orders.nc))])
    D = np.hstack([one, np.zeros((n_sets, orders.nd))])
    if orders.nc + orders.nd:
        ya = lfilter_batch(A, one, Y[:, None])
        w = lfilter_batch(B, F, shift(U[:, None], orders.nk))
        C, D = noise_model_stack((ya - w)[:, 0], orders.nc, orders.nd)
    F = stabilize(F)
    theta = np.hstack([A[:, 1:], B, C[:, 1:], D[:, 1:], F[:, 1:], np.zeros((n_sets, n_p + n_r))])
    return theta, ok


def _simulate_stack(A, B, F, U, nk, Y=None, n_free=None):
    """Simulated outputs; with ``Y`` the free response of ``1/(AF)`` is fitted
    too: `n_free` impulses at ``t = 0 ..`` (default the order of ``AF``, the
    initial state; ``max(na, nb + nk - 1)`` when the presample of the input
    is unknown as well, ``ic="exclude"``)."""
    den = polymul_batch(A, F)
    ys = lfilter_batch(B, den, shift(U[:, None], nk))[:, 0]
    n = den.shape[1] - 1 if n_free is None else n_free
    if Y is None or n == 0:
        return ys
    n_sets, n_t = Y.shape
    imp = np.zeros((n_sets, 1, n_t))
    imp[:, 0, 0] = 1.0
    h = lfilter_batch(np.ones((n_sets, 1)), den, imp)[:, 0]
    basis = np.stack([shift(h, k) for k in range(n)], axis=-1)
    coef = np.einsum("npq,nq->np", np.linalg.pinv(basis), Y - ys)
    return ys + np.einsum("ntp,np->nt", basis, coef)


def _sandwich(Hinv: np.ndarray, J: np.ndarray, e: np.ndarray, dof: int) -> np.ndarray:
    """Covariance robust to coloured residuals (Newey-West, Bartlett window).

    ``H^-1 S H^-1`` with ``S = sum_k w_k r_k sum_t (J_t J_(t-k)^T + J_(t-k) J_t^T)``,
    ``r_k`` the residual autocovariance at lag ``k <= L = min(10, T // 5)``.
    Used for ARX and OE, whose noise models are white, so that their
    confidence intervals stay honest when the real noise is coloured.
    """
    n_t = e.shape[1]
    L = max(1, min(10, n_t // 5))
    S = np.zeros_like(Hinv)
    for k in range(L + 1):
        r_k = np.einsum("nt,nt->n", e[:, k:], e[:, : n_t - k]) / dof
        M = np.einsum("ntp,ntq->npq", J[:, k:], J[:, : n_t - k])
        if k:
            M = (1.0 - k / (L + 1.0)) * (M + np.swapaxes(M, 1, 2))
        S += r_k[:, None, None] * M
    return Hinv @ S @ Hinv


def _physical_with_cov(theta, cov, orders: Orders, ic: str, ts_s: float):
    """tau, kappa, pole and their delta-method (co)variances."""
    A, B, _, _, F, _, _ = unpack(theta, orders, ic)
    tau, kappa, pole = physical_parameters(A, B, F, ts_s)
    s = orders.slices()
    idx = np.r_[
        np.arange(s["a"].start, s["a"].stop), np.arange(s["b"].start, s["b"].stop), np.arange(s["f"].start, s["f"].stop)
    ]
    grad = np.zeros((theta.shape[0], 2, theta.shape[1]))
    for j in idx:
        h = 1e-6 * np.maximum(1.0, np.abs(theta[:, j]))
        tp, tm = theta.copy(), theta.copy()
        tp[:, j] += h
        tm[:, j] -= h
        Ap, Bp, _, _, Fp, _, _ = unpack(tp, orders, ic)
        Am, Bm, _, _, Fm, _, _ = unpack(tm, orders, ic)
        t1, k1, _ = physical_parameters(Ap, Bp, Fp, ts_s)
        t2, k2, _ = physical_parameters(Am, Bm, Fm, ts_s)
        with np.errstate(invalid="ignore"):
            grad[:, 0, j] = (t1 - t2) / (2 * h)
            grad[:, 1, j] = (k1 - k2) / (2 * h)
    with np.errstate(invalid="ignore"):
        pc = np.einsum("nip,npq,njq->nij", grad, cov, grad)
    return tau, kappa, pole, pc


def _stack_inputs(Y, U, structure: str, orders: Orders | None, ic: str, names: Sequence[str] | None):
    """The records as float arrays, the orders (default: the structure's), the structure in lower case and
    the data-set names (default ``set i``), after checking the shapes and `ic`.

    Raises
    ------
    ValueError
        `Y` and `U` of different shapes, an unknown structure or `ic`.
    """
    Y = np.atleast_2d(np.asarray(Y, dtype=float))
    U = np.atleast_2d(np.asarray(U, dtype=float))
    if Y.shape != U.shape:
        raise ValueError(f"Y and U must have the same shape, got {Y.shape} and {U.shape}")
    orders = orders or make_orders(structure)
    structure = structure.lower()
    check_ic(ic, orders, structure)
    n_sets = Y.shape[0]
    names = list(names) if names is not None else [f"set {i}" for i in range(n_sets)]
    return Y, U, orders, structure, names


def _search(Y, U, orders: Orders, ic: str, options: PemOptions):
    """``(theta, ok, cost, iterations, converged)`` of every row: least squares for ARX, otherwise the
    prediction-error search from :func:`_initial`."""
    n_sets = Y.shape[0]
    theta, ok = _initial(Y, U, orders, ic, options)
    if orders.nc + orders.nd + orders.nf == 0:
        theta, ok_ls = arx_stack(Y, U, orders, ic)
        ok &= ok_ls
        theta = np.where(ok[:, None], theta, 0.0)
        e, _ = residuals(theta, Y, U, orders, ic)
        cost = 0.5 * np.einsum("nt,nt->n", e, e)
        iters = np.zeros(n_sets, dtype=int)
        conv = np.ones(n_sets, dtype=bool)
    else:
        theta, cost, iters, conv = levenberg_marquardt(theta, Y, U, orders, ic, options)
    return theta, ok, cost, iters, conv


def _covariance(theta, cost, Y, U, orders: Orders, ic: str):
    """``(cov, noise variance, samples in the criterion)`` of every row's estimate: the sandwich for ARX
    and OE (white noise models), ``sigma^2 H^-1`` for the structures with a noise model."""
    n_t = Y.shape[1]
    e, cache = residuals(theta, Y, U, orders, ic)
    J = jacobian(theta, cache, orders, ic)
    n_par = theta.shape[1]
    n_used = n_t - (orders.n_excluded if ic == "exclude" else 0)  # prediction errors in the criterion
    dof = max(n_used - n_par, 1)
    sigma2 = 2.0 * cost / dof
    with np.errstate(all="ignore"):
        Hinv = np.linalg.pinv(np.einsum("ntp,ntq->npq", J, J))
        if orders.nc + orders.nd == 0:
            cov_all = _sandwich(Hinv, J, e, dof)
        else:
            cov_all = sigma2[:, None, None] * Hinv
    return cov_all, sigma2, n_used


def _quality_flags(tau_ms, tau_std, p, kappa, converged, max_tau_rel_std, max_iter) -> list[str]:
    """Why a model's figures are doubtful (empty: they are not)."""
    flags = []
    if not np.isfinite(tau_ms):
        flags.append("no stable pole: tau undefined")
    elif abs(p.imag) > 1e-9 * max(abs(p), 1e-300):
        flags.append("dominant pole is complex (oscillatory), tau from its modulus")
    elif p.real <= 0:
        flags.append("dominant pole is negative (not a first-order lag)")
    if not np.isfinite(tau_std) or (np.isfinite(tau_ms) and tau_std > max_tau_rel_std * abs(tau_ms)):
        flags.append(f"tau poorly determined (std {tau_std:.3g} ms > {max_tau_rel_std:.0%} of {tau_ms:.3g} ms)")
    if kappa <= 0:
        flags.append("static gain is not positive")
    if not converged:
        flags.append(f"search did not converge in {max_iter} iterations")
    return flags


def _row_model(i: int, fig: dict, structure: str, orders: Orders, ts: float, ic: str, names, max_tau_rel_std, options):
    """Row `i` of the stacked estimate (`fig`: the arrays of :func:`fit_stack`) as a model, or the error of a
    rank-deficient regression."""
    if not fig["ok"][i]:
        return IdentificationError(
            f"{names[i]}: the regression is rank deficient - the input does not excite "
            f"{structure} with {orders} (too few distinct levels?)"
        )
    pc, A, B, C, D, F, P, R = fig["pc"], *fig["polys"]
    npar = orders.n_params
    tau_ms = float(fig["tau_s"][i] * 1e3)
    tau_std = float(np.sqrt(max(pc[i, 0, 0], 0.0)) * 1e3) if np.isfinite(pc[i, 0, 0]) else np.nan
    p = fig["pole"][i]
    flags = _quality_flags(tau_ms, tau_std, p, fig["kappa"][i], fig["conv"][i], max_tau_rel_std, options.max_iter)
    return PolynomialModel(
        structure=structure,
        A=A[i].copy(),
        B=B[i].copy(),
        C=C[i].copy(),
        D=D[i].copy(),
        F=F[i].copy(),
        nk=orders.nk,
        ts_s=float(ts),
        ic=ic,
        x0=np.concatenate([P[i], R[i]]),
        cov=fig["cov"][i, :npar, :npar].copy(),
        noise_variance=float(fig["sigma2"][i]),
        bfr=float(fig["bfr"][i]),
        tau_ms=tau_ms,
        kappa=float(fig["kappa"][i]),
        tau_std_ms=tau_std,
        kappa_std=float(np.sqrt(max(pc[i, 1, 1], 0.0))),
        tau_kappa_cov_ms=float(pc[i, 0, 1] * 1e3),
        pole=complex(p),
        name=names[i],
        n_samples=fig["n_used"],
        iterations=int(fig["iters"][i]),
        converged=bool(fig["conv"][i]),
        cost=float(fig["cost"][i]),
        flags=flags,
    )


def fit_stack(
    Y: np.ndarray,
    U: np.ndarray,
    structure: str = "bj",
    orders: Orders | None = None,
    *,
    ts: float = 1.0,
    ic: str = "zero",
    names: Sequence[str] | None = None,
    options: PemOptions | None = None,
    max_tau_rel_std: float = DEFAULT_MAX_TAU_REL_STD,
) -> list[PolynomialModel | IdentificationError]:
    """Identify one structure on a stack of equally long records at once.

    Parameters
    ----------
    Y, U : ndarray, shape (N, T)
        Outputs and inputs, one data set per row, already validated (:func:`validate_record`).
    structure : {"arx", "oe", "armax", "bj"}
    orders : Orders, optional
        Default: the paper's orders for ``structure`` (:data:`STRUCTURES`).
    ts : float
        Sample time in seconds.
    ic : {"zero", "estimate", "exclude"}
        Initial-condition convention (see :mod:`retherm.sysid.pem`); ``"exclude"`` for ARX only.
    names : sequence of str, optional
        Data-set names used in models and error messages.
    options : PemOptions
    max_tau_rel_std : float
        Flag models whose ``tau`` has a larger relative standard deviation.

    Returns
    -------
    list
        One :class:`PolynomialModel` per row, or an :class:`IdentificationError` for a row that could not
        be identified.
    """
    options = options or PemOptions()
    Y, U, orders, structure, names = _stack_inputs(Y, U, structure, orders, ic, names)
    n_sets, n_t = Y.shape
    need = _min_samples(orders, ic)
    if n_t < need:
        return [
            IdentificationError(f"{nm}: too short, {n_t} samples ({structure} with {orders} needs {need})")
            for nm in names
        ]
    theta, ok, cost, iters, conv = _search(Y, U, orders, ic, options)
    cov_all, sigma2, n_used = _covariance(theta, cost, Y, U, orders, ic)
    tau_s, kappa, pole, pc = _physical_with_cov(theta, cov_all, orders, ic, ts)
    A, B, C, D, F, P, R = unpack(theta, orders, ic)
    # the simulated output of BFR: from rest ("zero"), else with the free response fitted too
    n_free = orders.n_excluded if ic == "exclude" else None
    y_sim = _simulate_stack(A, B, F, U, orders.nk, None if ic == "zero" else Y, n_free)
    bfr = best_fit_rate(Y, y_sim)
    fig = dict(ok=ok, cost=cost, iters=iters, conv=conv, cov=cov_all, sigma2=sigma2, n_used=n_used, tau_s=tau_s)
    fig.update(kappa=kappa, pole=pole, pc=pc, polys=(A, B, C, D, F, P, R), bfr=bfr)
    return [_row_model(i, fig, structure, orders, ts, ic, names, max_tau_rel_std, options) for i in range(n_sets)]


def fit(
    y,
    u,
    structure: str = "bj",
    *,
    na: int | None = None,
    nb: int | None = None,
    nc: int | None = None,
    nd: int | None = None,
    nf: int | None = None,
    nk: int | None = None,
    ts: float = 1.0,
    ic: str = "zero",
    name: str = "data",
    options: PemOptions | None = None,
    max_tau_rel_std: float = DEFAULT_MAX_TAU_REL_STD,
) -> PolynomialModel:
    """Identify a polynomial model of one input/output record.

    Parameters
    ----------
    y, u : array_like, shape (T,)
        Output (e.g. temperature rise, degC) and input (laser power, mW).
    structure : {"arx", "oe", "armax", "bj"}, default "bj"
        ``A y = B/F u(t-nk) + C/D e`` restricted to ARX (``A, B``), OE
        (``B, F``), ARMAX (``A, B, C``) or Box-Jenkins (``B, C, D, F``).
    na, nb, nc, nd, nf, nk : int, optional
        Orders; ``nb`` counts coefficients of ``B``.  Defaults are the
        paper's: ``nb=2, nk=1`` and first order elsewhere.
    ts : float, default 1.0
        Sample time in seconds (1e-3 for the retina data).
    ic : {"zero", "estimate", "exclude"}, default "zero"
        ``"zero"``: the record starts at rest; ``"estimate"``: the initial
        state is estimated with the parameters; ``"exclude"`` (ARX only): the
        classic regression of MATLAB's and Octave's ``arx``, nothing assumed
        before the record, the criterion from sample ``max(na, nb + nk - 1)``
        on.  Recorded in ``model.ic``.
    name : str
        Name used in error messages and stored in the model.
    options : PemOptions, optional
        Iteration limits and tolerances of the search.
    max_tau_rel_std : float, default 0.3
        Flag the model when ``std(tau) / tau`` exceeds this.

    Returns
    -------
    PolynomialModel

    Raises
    ------
    IdentificationError
        Bad record (NaN, constant or zero input, too short, mismatched
        lengths) or a rank-deficient regression.
    ValueError
        Unknown structure, order or ``ic``.

    Examples
    --------
    >>> m = fit(y, u, structure="bj", nb=2, nc=1, nd=1, nf=1, nk=1, ts=1e-3)  # doctest: +SKIP
    >>> m.tau_ms, m.kappa, m.bfr  # doctest: +SKIP
    """
    orders = make_orders(structure, na=na, nb=nb, nc=nc, nd=nd, nf=nf, nk=nk)
    check_ic(ic, orders, structure)
    y, u = validate_record(y, u, name, _min_samples(orders, ic))
    res = fit_stack(
        y[None],
        u[None],
        structure,
        orders,
        ts=ts,
        ic=ic,
        names=[name],
        options=options,
        max_tau_rel_std=max_tau_rel_std,
    )[0]
    if isinstance(res, Exception):
        raise res
    return res
