"""Population of identified sites: Table 1 and the tau-kappa correlation.

Table 1 of the paper gives min, max and mean +- std of the BFR, tau and
kappa over the 528 Box-Jenkins models; :func:`table1` computes the same over
a list of models, leaving out (and counting) the flagged ones.

The correlation ``kappa = a tau + b +- band`` (the paper's Eq. 4,
``a = 17.33 / s, b = 0.36, band 0.2``) is fitted three ways:

* ``"ols"``  ordinary least squares of kappa on tau.  Biased towards zero
  slope (attenuation) because tau is itself an estimate with errors.
* ``"york"`` errors-in-variables: York et al. (2004) straight line with
  per-site standard deviations of tau and kappa *and their correlation*
  (from each model's covariance), plus an intrinsic scatter of kappa about the
  line (the physiological spread that Eq. 4's band describes) chosen so that
  the reduced chi-square (MSWD) is 1.
* ``"deming"`` errors-in-variables with one error-variance ratio
  ``lambda = (mean var(kappa) + scatter^2) / mean var(tau)``.

The band is a half-width about the fitted line containing a fraction
``coverage`` of the sites' vertical residuals (default 1.0: all of them, an
envelope like the paper's; ``band_95`` is always reported too).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from retherm import paper
from retherm.band import PAPER_CORRELATION as _BAND_PAPER_CORRELATION

__all__ = [
    "PAPER_TABLE1",
    "PAPER_CORRELATION",
    "table1",
    "format_table1",
    "CorrelationFit",
    "fit_correlation",
    "correlation_from_models",
]

#: the paper's Table 1 ([min, max], mean, std), 528 BJ models (retherm.paper)
PAPER_TABLE1 = dict(paper.TABLE1)
#: the paper's Eq. 4: kappa = 17.33 * tau[s] + 0.36 +- 0.2 (retherm.paper), under the keys of a models file
PAPER_CORRELATION = dict(_BAND_PAPER_CORRELATION)


def _stats(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return {"min": None, "max": None, "mean": None, "std": None}
    return {
        "min": float(x.min()),
        "max": float(x.max()),
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
    }


def table1(models, include_flagged: bool = False) -> dict:
    """Min, max, mean and std (``ddof=1``) of BFR, tau and kappa.

    Parameters
    ----------
    models : sequence of PolynomialModel
    include_flagged : bool, default False
        Include models with flags (poorly determined tau, ...).

    Returns
    -------
    dict
        ``{"n", "n_flagged", "n_excluded", "bfr": {...}, "tau_ms": {...},
        "kappa": {...}}``.
    """
    models = list(models)
    flagged = [m for m in models if m.flags]
    use = [m for m in models if include_flagged or not m.flags]
    use = [m for m in use if np.isfinite(m.tau_ms) and np.isfinite(m.kappa)]
    return {
        "n": len(use),
        "n_flagged": len(flagged),
        "n_excluded": len(models) - len(use),
        "bfr": _stats([m.bfr for m in use]),
        "tau_ms": _stats([m.tau_ms for m in use]),
        "kappa": _stats([m.kappa for m in use]),
    }


def format_table1(summary: dict, title: str = "Table 1") -> str:
    """Table 1 of this run printed beside the paper's."""
    rows = [("BFR %", "bfr", 2), ("tau ms", "tau_ms", 2), ("kappa degC/mW", "kappa", 2)]
    lines = [
        f"{title}: {summary['n']} models ({summary['n_excluded']} excluded: flagged or undefined)",
        f"{'':15s}{'this run [min, max]':>22s}{'mean +- std':>17s}   {'paper [min, max]':>18s}{'mean +- std':>16s}",
    ]
    for label, key, nd in rows:
        s = summary[key]
        p = PAPER_TABLE1[key]
        if s["min"] is None:
            mine = f"{'-':>22s}{'-':>17s}"
        else:
            rng = "[{:.{n}f}, {:.{n}f}]".format(s["min"], s["max"], n=nd)
            ms = "{:.{n}f} +- {:.{n}f}".format(s["mean"], s["std"], n=nd)
            mine = f"{rng:>22s}{ms:>17s}"
        prng = f"[{p[0]:.2f}, {p[1]:.2f}]"
        pms = f"{p[2]:.2f} +- {p[3]:.2f}"
        lines.append(f"{label:15s}{mine}   {prng:>18s}{pms:>16s}")
    return "\n".join(lines)


@dataclass
class CorrelationFit:
    """A fitted line ``kappa = slope_per_s * tau_s + intercept`` and its band."""

    method: str
    slope_per_s: float
    intercept: float
    band: float
    band_95: float
    residual_std: float
    slope_std: float
    intercept_std: float
    n: int
    coverage: float
    intrinsic_scatter: float = 0.0

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in asdict(self).items()}


def _band(res: np.ndarray, coverage: float) -> tuple[float, float]:
    a = np.abs(res)
    return float(np.quantile(a, coverage)), float(np.quantile(a, 0.95))


def _ols(x, y):
    X = np.column_stack([x, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    s2 = res @ res / max(x.size - 2, 1)
    cov = s2 * np.linalg.inv(X.T @ X)
    return coef[0], coef[1], np.sqrt(cov[0, 0]), np.sqrt(cov[1, 1]), 0.0


def _york_once(x, y, sx, sy, r, b0, tol=1e-12, max_iter=200):
    wx, wy = 1.0 / sx**2, 1.0 / sy**2
    alpha = np.sqrt(wx * wy)
    b = b0
    for _ in range(max_iter):
        W = wx * wy / (wx + b * b * wy - 2 * b * r * alpha)
        xb, yb = np.sum(W * x) / np.sum(W), np.sum(W * y) / np.sum(W)
        U, V = x - xb, y - yb
        beta = W * (U / wy + b * V / wx - (b * U + V) * r / alpha)
        b_new = np.sum(W * beta * V) / np.sum(W * beta * U)
        if abs(b_new - b) <= tol * max(abs(b), 1.0):
            b = b_new
            break
        b = b_new
    W = wx * wy / (wx + b * b * wy - 2 * b * r * alpha)
    xb, yb = np.sum(W * x) / np.sum(W), np.sum(W * y) / np.sum(W)
    a = yb - b * xb
    U, V = x - xb, y - yb
    beta = W * (U / wy + b * V / wx - (b * U + V) * r / alpha)
    xa = xb + beta
    xab = np.sum(W * xa) / np.sum(W)
    u = xa - xab
    sb = np.sqrt(1.0 / np.sum(W * u * u))
    sa = np.sqrt(1.0 / np.sum(W) + xab**2 * sb**2)
    mswd = np.sum(W * (y - b * x - a) ** 2) / max(x.size - 2, 1)
    return b, a, sb, sa, mswd


def _york(x, y, sx, sy, r):
    b0 = _ols(x, y)[0]
    # intrinsic scatter of y about the line so that MSWD = 1
    b, a, sb, sa, mswd = _york_once(x, y, sx, sy, r, b0)
    if mswd <= 1.0:
        return b, a, sb, sa, 0.0
    lo, hi = 0.0, float(np.std(y)) + 1e-12
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        syi = np.sqrt(sy**2 + mid**2)
        _, _, _, _, m = _york_once(x, y, sx, syi, r * sy / syi, b)
        lo, hi = (mid, hi) if m > 1.0 else (lo, mid)
    s_int = 0.5 * (lo + hi)
    syi = np.sqrt(sy**2 + s_int**2)
    b, a, sb, sa, _ = _york_once(x, y, sx, syi, r * sy / syi, b)
    return b, a, sb, sa, s_int


def _deming(x, y, lam):
    mx, my = x.mean(), y.mean()
    sxx, syy, sxy = np.var(x), np.var(y), np.mean((x - mx) * (y - my))
    b = (syy - lam * sxx + np.sqrt((syy - lam * sxx) ** 2 + 4 * lam * sxy**2)) / (2 * sxy)
    a = my - b * mx
    # jackknife standard errors
    n = x.size
    bs = np.empty(n)
    as_ = np.empty(n)
    idx = np.arange(n)
    for i in range(n):
        m = idx != i
        xi, yi = x[m], y[m]
        mxi, myi = xi.mean(), yi.mean()
        sxx_i, syy_i = np.var(xi), np.var(yi)
        sxy_i = np.mean((xi - mxi) * (yi - myi))
        bs[i] = (syy_i - lam * sxx_i + np.sqrt((syy_i - lam * sxx_i) ** 2 + 4 * lam * sxy_i**2)) / (2 * sxy_i)
        as_[i] = myi - bs[i] * mxi
    sb = np.sqrt((n - 1) / n * np.sum((bs - bs.mean()) ** 2))
    sa = np.sqrt((n - 1) / n * np.sum((as_ - as_.mean()) ** 2))
    return b, a, sb, sa


def fit_correlation(
    tau_s, kappa, tau_std_s=None, kappa_std=None, tau_kappa_cov=None, method: str = "york", coverage: float = 1.0
) -> CorrelationFit:
    """Fit ``kappa = a * tau + b`` and its band.

    Parameters
    ----------
    tau_s, kappa : array_like
        Time constants in seconds and static gains of the sites.
    tau_std_s, kappa_std, tau_kappa_cov : array_like, optional
        Per-site standard deviations and covariance (``s`` and ``s * degC/mW``)
        of the estimates; needed for ``"york"`` and ``"deming"``.
    method : {"york", "deming", "ols"}
    coverage : float in (0, 1], default 1.0
        Fraction of sites the band contains.

    Returns
    -------
    CorrelationFit
    """
    x = np.asarray(tau_s, dtype=float)
    y = np.asarray(kappa, dtype=float)
    if x.size < 3:
        raise ValueError(f"need at least 3 sites for a correlation, got {x.size}")
    s_int = 0.0
    if method == "ols":
        b, a, sb, sa, _ = _ols(x, y)
    elif method in ("york", "deming"):
        if tau_std_s is None or kappa_std is None:
            raise ValueError(f"method {method!r} needs tau_std_s and kappa_std")
        sx = np.maximum(np.asarray(tau_std_s, dtype=float), 1e-12)
        sy = np.maximum(np.asarray(kappa_std, dtype=float), 1e-12)
        cxy = np.zeros_like(x) if tau_kappa_cov is None else np.asarray(tau_kappa_cov, dtype=float)
        r = np.clip(cxy / (sx * sy), -0.999, 0.999)
        b, a, sb, sa, s_int = _york(x, y, sx, sy, r)
        if method == "deming":
            lam = (np.mean(sy**2) + s_int**2) / np.mean(sx**2)
            b, a, sb, sa = _deming(x, y, lam)
    else:
        raise ValueError(f"unknown method {method!r}; expected 'york', 'deming' or 'ols'")
    res = y - (b * x + a)
    band, band95 = _band(res, coverage)
    return CorrelationFit(
        method=method,
        slope_per_s=float(b),
        intercept=float(a),
        band=band,
        band_95=band95,
        residual_std=float(np.std(res, ddof=2)),
        slope_std=float(sb),
        intercept_std=float(sa),
        n=int(x.size),
        coverage=float(coverage),
        intrinsic_scatter=float(s_int),
    )


def correlation_from_models(models, method: str = "york", coverage: float = 1.0, include_flagged: bool = False) -> dict:
    """All three correlation fits over a list of models.

    Returns
    -------
    dict
        The fit of ``method`` at the top level (``slope_per_s``,
        ``intercept``, ``band``, ...) and every method under ``"fits"``,
        with the paper's values under ``"paper"``.
    """
    use = [
        m
        for m in models
        if (include_flagged or not m.flags)
        and np.isfinite(m.tau_ms)
        and np.isfinite(m.kappa)
        and np.isfinite(m.tau_std_ms)
        and np.isfinite(m.kappa_std)
    ]
    if len(use) < 3:
        return {
            "n": len(use),
            "method": method,
            "slope_per_s": None,
            "intercept": None,
            "band": None,
            "fits": {},
            "paper": PAPER_CORRELATION,
            "note": "fewer than 3 usable models",
        }
    tau = np.array([m.tau_ms for m in use]) * 1e-3
    kap = np.array([m.kappa for m in use])
    st = np.array([m.tau_std_ms for m in use]) * 1e-3
    sk = np.array([m.kappa_std for m in use])
    ctk = np.array([m.tau_kappa_cov_ms for m in use]) * 1e-3
    fits = {mth: fit_correlation(tau, kap, st, sk, ctk, mth, coverage).to_dict() for mth in ("york", "deming", "ols")}
    out = dict(fits[method])
    out["fits"] = fits
    out["paper"] = PAPER_CORRELATION
    return out
