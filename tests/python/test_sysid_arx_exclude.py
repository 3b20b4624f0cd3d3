"""ARX in the classic regression convention of MATLAB's and Octave's ``arx`` (``ic="exclude"``):
the regression starts after the first ``n0 = max(na, nb + nk - 1)`` samples and assumes nothing
before the record, checked against a least-squares solve written here from the definition, against
known digits of an exactly first-order record, and against ``ic="zero"`` on records that do and do
not start at rest."""

import json
import math

import numpy as np
import pytest
import retherm.sysid as sid
from retherm.sysid.cli import main as identify

TS = 1e-3


def regression_by_definition(y, u, na, nb, nk):
    """theta = [a1..a_na, b0..b_{nb-1}] of y(t) + a1 y(t-1) + ... = b0 u(t-nk) + ... + e(t),
    least squares over t = n0 .. T-1 only (every regressor inside the record), and its residuals."""
    n0 = max(na, nb + nk - 1)
    rows = [[-y[t - k] for k in range(1, na + 1)] + [u[t - nk - k] for k in range(nb)] for t in range(n0, len(y))]
    phi = np.array(rows)
    theta, *_ = np.linalg.lstsq(phi, y[n0:], rcond=None)
    return theta, y[n0:] - phi @ theta, n0


def _record(seed, n=60, hot=True):
    """A first-order-like site with noise whose record starts mid-response (y(-1), u(-1) != 0) if `hot`."""
    rng = np.random.default_rng(seed)
    u = np.r_[np.full(10, 40.0), np.full(25, 80.0), np.full(n - 35, 20.0)] + rng.normal(0, 2.0, n)
    y = np.zeros(n)
    prev_y, prev_u = (12.0, 40.0) if hot else (0.0, 0.0)
    for t in range(n):
        y[t] = 0.95 * prev_y + 0.03 * prev_u + rng.normal(0, 0.05)
        prev_y, prev_u = y[t], u[t]
    return y, u


@pytest.mark.parametrize(("na", "nb", "nk"), [(1, 2, 1), (2, 3, 2), (3, 1, 1), (1, 3, 3), (2, 2, 0)])
def test_exclude_is_the_least_squares_regression_after_n0_samples(na, nb, nk):
    y, u = _record(seed=na * 100 + nb * 10 + nk)
    theta, res, n0 = regression_by_definition(y, u, na, nb, nk)
    m = sid.fit(y, u, "arx", na=na, nb=nb, nk=nk, ts=TS, ic="exclude")
    assert m.ic == "exclude" and m.x0.size == 0
    np.testing.assert_allclose(m.A[1:], theta[:na], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(m.B, theta[na:], rtol=1e-9, atol=1e-12)
    assert m.n_samples == len(y) - n0
    assert m.cost == pytest.approx(0.5 * res @ res, rel=1e-9)
    assert m.noise_variance == pytest.approx(res @ res / (len(y) - n0 - na - nb), rel=1e-9)


def test_known_digits_of_an_exact_record_that_starts_hot():
    # y(t) = 0.9 y(t-1) + 0.3 u(t-1) + 0.2 u(t-2), the record starting with the site heated before it
    # (y(-1) = 30, u(-1) = 10): ARX(1, 2, 1) in the regression convention (n0 = 2) recovers a1 = -0.9,
    # b = [0.3, 0.2] exactly, so tau = -1 ms / ln 0.9 = 9.4912215810 ms and kappa = 0.5 / 0.1 = 5 degC/mW.
    rng = np.random.default_rng(3)
    u = rng.uniform(0.0, 20.0, 40)
    y = np.empty(40)
    y[0] = 0.9 * 30.0 + 0.3 * 10.0 + 0.2 * 10.0
    y[1] = 0.9 * y[0] + 0.3 * u[0] + 0.2 * 10.0
    for t in range(2, 40):
        y[t] = 0.9 * y[t - 1] + 0.3 * u[t - 1] + 0.2 * u[t - 2]
    m = sid.fit(y, u, "arx", na=1, nb=2, nk=1, ts=TS, ic="exclude")
    np.testing.assert_allclose(np.r_[m.A, m.B], [1.0, -0.9, 0.3, 0.2], atol=1e-12)
    assert m.tau_ms == pytest.approx(9.4912215810, abs=1e-9)
    assert m.kappa == pytest.approx(5.0, abs=1e-10)
    assert m.cost == pytest.approx(0.0, abs=1e-18) and m.bfr == pytest.approx(100.0, abs=1e-6)
    # zero initial state takes u(-1) = 0 in the row of t = 1, which is then false: the estimate is biased
    # (the row of t = 0 is all zeros then, so with n0 = 1 the two conventions would agree)
    z = sid.fit(y, u, "arx", na=1, nb=2, nk=1, ts=TS, ic="zero")
    assert np.max(np.abs(np.r_[z.A, z.B] - [1.0, -0.9, 0.3, 0.2])) > 1e-3 and z.cost > 1.0


def test_exclude_differs_from_zero_unless_the_record_starts_at_rest():
    y, u = _record(seed=7, hot=True)
    ex = sid.fit(y, u, "arx", ts=TS, ic="exclude")
    ze = sid.fit(y, u, "arx", ts=TS, ic="zero")
    assert not np.allclose(np.r_[ex.A, ex.B], np.r_[ze.A, ze.B], rtol=1e-3)
    assert ex.tau_ms == pytest.approx(-1.0 / math.log(0.95), rel=0.1)  # close to the truth, 19.5 ms
    # at rest for the first n0 = 2 samples (no power, no rise: the retina protocol's 10 ms at 0 mW),
    # "zero" assumes nothing false and the two conventions give the same regression
    y0, u0 = _record(seed=7, hot=False)
    u0[:2] = 0.0
    y0[:2] = 0.0
    a = sid.fit(y0, u0, "arx", ts=TS, ic="exclude")
    b = sid.fit(y0, u0, "arx", ts=TS, ic="zero")
    np.testing.assert_allclose(np.r_[a.A, a.B], np.r_[b.A, b.B], rtol=1e-10)


def test_exclude_is_for_arx_only():
    y, u = _record(seed=1)
    with pytest.raises(ValueError, match="ic='exclude'.*ARX"):
        sid.fit(y, u, "bj", ts=TS, ic="exclude")
    with pytest.raises(ValueError, match="ic must be one of"):
        sid.fit(y, u, "arx", ts=TS, ic="backcast")


def test_identify_cli_ic_exclude(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for k in range(3):
        y, u = _record(seed=20 + k)
        sid.write_csv(data / f"site_{k}.csv", np.arange(y.size, dtype=float), u, y)
    out = tmp_path / "models.json"
    assert identify([str(data), "--out", str(out), "--structures", "arx", "--ic", "exclude", "--no-progress"]) == 0
    doc = json.loads(out.read_text())
    assert doc["ic"] == "exclude" and all(d["models"]["arx"]["ic"] == "exclude" for d in doc["datasets"])
    with pytest.raises(SystemExit) as exc:  # the default structures include OE, ARMAX and BJ
        identify([str(data), "--out", str(out), "--ic", "exclude"])
    assert exc.value.code == 2
