"""Table 1 and the tau-kappa correlation (OLS against errors-in-variables)."""

import numpy as np
import pytest
import retherm.sysid as sid
from retherm.sysid.polynomial import PolynomialModel


def _line_data(seed, n=400, x_err=0.006, y_err=0.03, scatter=0.05, rho=0.6):
    rng = np.random.default_rng(seed)
    x_true = rng.lognormal(np.log(0.022), 0.5, n)
    y_true = 17.33 * x_true + 0.36 + scatter * rng.standard_normal(n)
    cov = np.array([[x_err**2, rho * x_err * y_err], [rho * x_err * y_err, y_err**2]])
    err = rng.multivariate_normal([0, 0], cov, n)
    return x_true + err[:, 0], y_true + err[:, 1], np.full(n, x_err), np.full(n, y_err), np.full(n, rho * x_err * y_err)


def test_york_unbiased_where_ols_attenuates():
    slopes = {"ols": [], "york": [], "deming": []}
    for seed in range(8):
        x, y, sx, sy, cxy = _line_data(seed)
        for m in slopes:
            slopes[m].append(sid.fit_correlation(x, y, sx, sy, cxy, method=m).slope_per_s)
    ols, york, dem = (np.mean(slopes[k]) for k in ("ols", "york", "deming"))
    # attenuation factor var(x)/(var(x)+x_err^2) ~ 0.85 with these numbers
    assert ols < 16.0
    assert york == pytest.approx(17.33, abs=0.6)
    assert dem == pytest.approx(17.33, abs=0.8)


def test_correlation_band_and_intrinsic_scatter():
    x, y, sx, sy, cxy = _line_data(3, x_err=1e-5, y_err=1e-3, scatter=0.05)
    fit = sid.fit_correlation(x, y, sx, sy, cxy, method="york", coverage=1.0)
    res = y - (fit.slope_per_s * x + fit.intercept)
    assert fit.band == pytest.approx(np.abs(res).max())
    assert fit.band_95 < fit.band
    assert fit.intrinsic_scatter == pytest.approx(0.05, rel=0.15)
    with pytest.raises(ValueError):
        sid.fit_correlation(x, y, method="york")
    with pytest.raises(ValueError):
        sid.fit_correlation(x[:2], y[:2], method="ols")


def _model(tau_ms, kappa, bfr, flags=()):
    one = np.ones(1)
    return PolynomialModel(
        "bj",
        one,
        np.ones(2),
        one,
        one,
        one,
        1,
        1e-3,
        bfr=bfr,
        tau_ms=tau_ms,
        kappa=kappa,
        tau_std_ms=1.0,
        kappa_std=0.05,
        tau_kappa_cov_ms=0.0,
        flags=list(flags),
    )


def test_table1_excludes_flagged():
    ms = [
        _model(10, 0.5, 90),
        _model(20, 0.7, 92),
        _model(30, 0.9, 94),
        _model(500, 9.0, 80, ["tau poorly determined"]),
    ]
    t = sid.table1(ms)
    assert t["n"] == 3 and t["n_flagged"] == 1 and t["n_excluded"] == 1
    assert t["tau_ms"]["max"] == 30 and t["tau_ms"]["mean"] == pytest.approx(20)
    assert t["bfr"]["std"] == pytest.approx(2.0)  # ddof = 1
    assert sid.table1(ms, include_flagged=True)["n"] == 4
    text = sid.format_table1(t)
    assert "84.19" in text and "[10.00, 30.00]" in text
