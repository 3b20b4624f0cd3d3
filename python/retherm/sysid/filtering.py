"""Batched polynomial filtering and polynomial utilities.

Every routine here works on a *stack* of ``N`` data sets at once.
Polynomials in the backward shift operator ``q^-1`` are stored as 2-D arrays
of shape ``(N, n + 1)`` with the coefficient of ``q^0`` first, so
``F = [[1, f1, ..., fn]]``.  Signals are 3-D arrays ``(N, M, T)``: ``M``
signals of ``T`` samples per data set, all filtered by the data set's own
polynomials.

All filters start from zero state (the signal is taken as zero before its
first sample), which is the convention of the whole package; non-zero
initial states are modelled explicitly by impulse inputs (see
:mod:`retherm.sysid.pem`).

Two implementations of the same recursion are used: for a few data sets, or
long records, :func:`scipy.signal.lfilter` per data set (compiled, exact for
any order); for many short records one time loop with every data set and
signal vectorised (Python loop of ``T`` steps, NumPy over ``N * M``).  Both
evaluate the difference equation in the same order of magnitude of rounding
error; the test-suite checks that they agree.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = [
    "lfilter_batch",
    "polymul_batch",
    "max_root_modulus",
    "stabilize",
    "shift",
]

#: use the vectorised time loop when there are at least this many data sets
VECTORISE_MIN_SETS = 8
#: ... and the records are at most this long
VECTORISE_MAX_SAMPLES = 400


def shift(x: np.ndarray, k: int) -> np.ndarray:
    """Delay signals along the last axis by ``k >= 0`` samples (zero fill)."""
    if k == 0:
        return x
    out = np.zeros_like(x)
    if k < x.shape[-1]:
        out[..., k:] = x[..., : x.shape[-1] - k]
    return out


def polymul_batch(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Product of two stacks of polynomials, ``(N, n1) x (N, n2) -> (N, n1+n2-1)``."""
    n1, n2 = p.shape[1], r.shape[1]
    out = np.zeros((p.shape[0], n1 + n2 - 1), dtype=float)
    for i in range(n1):
        out[:, i : i + n2] += p[:, i : i + 1] * r
    return out


def _fir(num: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Apply ``num(q^-1)`` (shape ``(N, nb)``) to ``x`` ``(N, M, T)``."""
    out = num[:, 0, None, None] * x
    for k in range(1, num.shape[1]):
        if np.any(num[:, k]):
            out = out + num[:, k, None, None] * shift(x, k)
    return out


def lfilter_batch(num: np.ndarray, den: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Filter stacked signals by per-data-set rational filters, zero state.

    Parameters
    ----------
    num : ndarray, shape (N, nb)
        Numerator coefficients in ``q^-1``.
    den : ndarray, shape (N, na + 1)
        Monic denominators (``den[:, 0] == 1``).
    x : ndarray, shape (N, M, T)
        Signals; every data set's ``M`` rows are filtered by its own filter.

    Returns
    -------
    ndarray, shape (N, M, T)
        ``num(q) / den(q) x`` with zero initial state.
    """
    n_sets, _, n_t = x.shape
    order = den.shape[1] - 1
    if n_sets < VECTORISE_MIN_SETS or n_t > VECTORISE_MAX_SAMPLES:
        out = np.empty_like(x, dtype=float)
        for i in range(n_sets):
            out[i] = signal.lfilter(num[i], den[i], x[i], axis=-1)
        return out
    z = _fir(num, x)
    if order == 0:
        return z
    # time loop, data sets and signals vectorised; layout (T, N, M)
    zt = np.ascontiguousarray(np.moveaxis(z, -1, 0))
    a = den[:, 1:]
    if order == 1:
        a1 = a[:, 0, None]
        for t in range(1, n_t):
            zt[t] -= a1 * zt[t - 1]
    elif order == 2:
        a1, a2 = a[:, 0, None], a[:, 1, None]
        zt[1] -= a1 * zt[0]
        for t in range(2, n_t):
            zt[t] -= a1 * zt[t - 1] + a2 * zt[t - 2]
    else:
        for t in range(1, n_t):
            for k in range(1, min(order, t) + 1):
                zt[t] -= a[:, k - 1, None] * zt[t - k]
    return np.moveaxis(zt, 0, -1)


def max_root_modulus(poly: np.ndarray) -> np.ndarray:
    """Largest root modulus of each monic polynomial in ``q^-1`` (0 for order 0).

    The roots of ``1 + p1 q^-1 + ... + pn q^-n`` are the roots of
    ``z^n + p1 z^(n-1) + ... + pn``, i.e. the poles of ``1/poly``.
    """
    order = poly.shape[1] - 1
    if order == 0:
        return np.zeros(poly.shape[0])
    if order == 1:
        return np.abs(poly[:, 1])
    comp = np.zeros((poly.shape[0], order, order))
    comp[:, 0, :] = -poly[:, 1:]
    idx = np.arange(order - 1)
    comp[:, idx + 1, idx] = 1.0
    with np.errstate(all="ignore"):
        bad = ~np.all(np.isfinite(comp), axis=(1, 2))
        comp[bad] = 0.0
        mod = np.abs(np.linalg.eigvals(comp)).max(axis=1)
    mod[bad] = np.inf
    return mod


def stabilize(poly: np.ndarray, margin: float = 1e-3) -> np.ndarray:
    """Reflect roots outside the unit circle into it (per data set).

    Roots ``r`` with ``|r| >= 1`` are replaced by ``1 / conj(r)``, and any
    root still closer to the unit circle than ``margin`` is pulled inside to
    modulus ``1 - margin``.  Polynomials already stable are returned
    unchanged (bit for bit).
    """
    out = np.array(poly, dtype=float, copy=True)
    if out.shape[1] <= 1:
        return out
    need = max_root_modulus(out) >= 1.0 - margin
    for i in np.flatnonzero(need):
        roots = np.roots(out[i])
        if not np.all(np.isfinite(roots)):
            out[i, 1:] = 0.0
            continue
        mod = np.abs(roots)
        big = mod >= 1.0
        roots[big] = 1.0 / np.conj(roots[big])
        mod = np.abs(roots)
        close = mod > 1.0 - margin
        roots[close] *= (1.0 - margin) / mod[close]
        out[i] = np.real(np.poly(roots))
    return out
