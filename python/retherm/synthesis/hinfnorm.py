"""H-infinity norm of discrete systems: SLICOT's ab13dd and a batched grid evaluation.

:func:`hinfnorm_slicot` is the exact reference: SLICOT AB13DD (through
slycot, as python-control uses it), the Bruinsma-Steinbuch / Boyd-Balakrishnan
level-set iteration, with its peak frequency.  AB13DD computes the
L-infinity norm; stability is checked here first (an unstable system has an
infinite H-infinity norm).

:func:`peak_gains` is the batched evaluation the optimiser uses over many
scenario plants at once: the largest singular value on a dense logarithmic
grid of ``(0, pi]`` rad/sample, to which the pole angles of each system
(and points at a few damping widths beside them) are added so that lightly
damped peaks cannot fall between grid points; the highest local maxima are
then refined by a vectorised bracketing zoom (9 points per bracket and
step, the bracket shrinking 5x per step) to machine-level accuracy in the
peak value.  The tests check it against ab13dd to 1e-8 relative on random
stable systems and on the paper's loop.
"""

from __future__ import annotations

import numpy as np

from .errors import UnstableLoopError

__all__ = ["hinfnorm_slicot", "peak_gains", "ss_response", "ss_peak_gains", "default_grid"]


def _abcd(sys):
    if isinstance(sys, tuple):
        a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in sys)
    else:
        a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (sys.A, sys.B, sys.C, sys.D))
    return a, b, c, d


def hinfnorm_slicot(sys, tol: float = 1e-10, check_stability: bool = True):
    """Exact H-infinity norm of a discrete system by SLICOT AB13DD.

    Parameters
    ----------
    sys : control.StateSpace or tuple (A, B, C, D)
        Discrete-time system (the sample time does not enter the result).
    tol : float
        AB13DD's relative tolerance.
    check_stability : bool
        Raise if a pole is on or outside the unit circle.

    Returns
    -------
    gpeak : float
        ``sup_w sigma_max(G(e^{jw}))``.
    wpeak : float
        The peak frequency, rad/sample in [0, pi] (divide by Ts for rad/s).

    Raises
    ------
    UnstableLoopError
        If `check_stability` and the system is not stable.
    """
    import slycot

    a, b, c, d = _abcd(sys)
    n = a.shape[0]
    if n and check_stability:
        rho = np.max(np.abs(np.linalg.eigvals(a)))
        if rho >= 1.0:
            raise UnstableLoopError(f"system is not stable (spectral radius {rho:.6g})")
    if n == 0:
        s = np.linalg.svd(d, compute_uv=False)
        return float(s[0]) if s.size else 0.0, 0.0
    gpeak, fpeak = slycot.ab13dd("D", "I", "N", "D", n, b.shape[1], c.shape[0], a, np.eye(n), b, c, d, tol)
    return float(gpeak), float(abs(fpeak))


def default_grid(n: int = 800, w_min: float = 1e-5) -> np.ndarray:
    """Grid of ``[0, pi]`` rad/sample: 0, logarithmic from `w_min`, denser near Nyquist."""
    w = np.geomspace(w_min, np.pi, n)
    tail = np.pi - np.geomspace(1e-4, 0.5, n // 8)
    return np.unique(np.r_[0.0, w, tail, np.pi])


def _pole_frequencies(poles, widths=(0.0, 0.5, 1.0, 2.0, 4.0)):
    """Grid points at and beside the angles of the poles (n_s, n_p) -> (n_s, k)."""
    poles = np.atleast_2d(poles)
    ang = np.abs(np.angle(poles))
    damp = np.maximum(1.0 - np.abs(poles), 1e-9)
    pts = [ang + sgn * k * damp for k in widths for sgn in ((1.0,) if k == 0 else (1.0, -1.0))]
    w = np.concatenate(pts, axis=1)
    return np.clip(w, 0.0, np.pi)


def peak_gains(
    evaluate, n_systems: int, poles=None, grid=None, n_peaks: int = 3, iterations: int = 16, points: int = 9
):
    """Peak gains of many systems from their frequency responses, vectorised.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(w) -> sigma`` with ``w`` of shape ``(n_systems, k)`` in
        rad/sample and ``sigma`` the largest singular value, same shape.
    n_systems : int
    poles : array (n_systems, n_p), optional
        Poles of each system; their angles are added to the grid.
    grid : array, optional
        Common frequency grid, rad/sample (default :func:`default_grid`).
    n_peaks : int
        Local maxima refined per system (the highest ones on the grid).
    iterations, points : int
        Zoom steps and points per bracket.

    Returns
    -------
    values : ndarray (n_systems, n_peaks)
        The refined local peak values, highest first (a system with fewer
        local maxima repeats its highest one).
    freqs : ndarray (n_systems, n_peaks)
        Their frequencies, rad/sample.
    """
    grid = default_grid() if grid is None else np.asarray(grid, dtype=float)
    w = np.broadcast_to(grid, (n_systems, grid.size))
    if poles is not None and np.size(poles):
        w = np.concatenate([w, _pole_frequencies(poles)], axis=1)
    w = np.sort(w, axis=1)
    f = evaluate(w)
    f = np.where(np.isfinite(f), f, np.inf)
    # local maxima (with the ends), highest n_peaks of them
    left = np.concatenate([np.full((n_systems, 1), -np.inf), f[:, :-1]], axis=1)
    right = np.concatenate([f[:, 1:], np.full((n_systems, 1), -np.inf)], axis=1)
    is_max = (f >= left) & (f >= right)
    score = np.where(is_max, f, -np.inf)
    idx = np.argsort(-score, axis=1)[:, :n_peaks]
    ok = np.isfinite(np.take_along_axis(score, idx, axis=1))
    idx = np.where(ok, idx, idx[:, :1])
    rows = np.arange(n_systems)[:, None]
    lo = w[rows, np.maximum(idx - 1, 0)]
    hi = w[rows, np.minimum(idx + 1, w.shape[1] - 1)]
    best_w = w[rows, idx]
    best_f = f[rows, idx]
    frac = np.linspace(0.0, 1.0, points + 2)
    for _ in range(iterations):
        pts = lo[..., None] + (hi - lo)[..., None] * frac  # (n_s, n_peaks, points+2)
        vals = evaluate(pts.reshape(n_systems, -1)).reshape(pts.shape)
        j = np.argmax(vals, axis=-1)
        vj = np.take_along_axis(vals, j[..., None], axis=-1)[..., 0]
        wj = np.take_along_axis(pts, j[..., None], axis=-1)[..., 0]
        better = vj > best_f
        best_f = np.where(better, vj, best_f)
        best_w = np.where(better, wj, best_w)
        step = (hi - lo) / (points + 1)
        lo = np.maximum(best_w - step, 0.0)
        hi = np.minimum(best_w + step, np.pi)
    order = np.argsort(-best_f, axis=1)
    return np.take_along_axis(best_f, order, axis=1), np.take_along_axis(best_w, order, axis=1)


def ss_response(a, b, c, d, w):
    """Frequency responses of stacked state-space systems.

    Parameters
    ----------
    a, b, c, d : arrays (n_s, n, n), (n_s, n, m), (n_s, p, n), (n_s, p, m)
    w : array (n_s, k), rad/sample

    Returns
    -------
    ndarray (n_s, k, p, m): ``C (e^{jw} I - A)^{-1} B + D``.
    """
    z = np.exp(1j * w)
    n = a.shape[-1]
    m_ = z[..., None, None] * np.eye(n) - a[:, None]
    x = np.linalg.solve(m_, np.broadcast_to(b[:, None], m_.shape[:-1] + (b.shape[-1],)))
    return c[:, None] @ x + d[:, None]


def ss_peak_gains(a, b, c, d, **kwargs):
    """H-infinity norms of stacked stable state-space systems by :func:`peak_gains`.

    Returns
    -------
    gpeak, wpeak : ndarray (n_s,)
    """
    a, b, c, d = (np.asarray(x, dtype=float) for x in (a, b, c, d))
    poles = np.linalg.eigvals(a)
    if np.any(np.abs(poles) >= 1.0):
        raise UnstableLoopError("ss_peak_gains: a system is not stable")

    def evaluate(w):
        return np.linalg.svd(ss_response(a, b, c, d, w), compute_uv=False)[..., 0]

    kwargs.setdefault("n_peaks", 2)
    vals, freqs = peak_gains(evaluate, a.shape[0], poles=poles, **kwargs)
    return vals[:, 0], freqs[:, 0]
