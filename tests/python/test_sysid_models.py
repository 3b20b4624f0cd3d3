"""Estimation maths of retherm.sysid: exact recovery, least squares, bias, IC."""

import numpy as np
import pytest
import retherm.sysid as sid
from retherm.sysid import synthetic
from retherm.sysid.filtering import lfilter_batch, max_root_modulus, stabilize
from retherm.sysid.pem import jacobian, residuals
from retherm.sysid.polynomial import Orders
from scipy import signal

TS = 1e-3


def _site(tau_s=0.02, kappa=0.7, p1=30.0, p2=45.0):
    u = synthetic.two_level_input(p1, p2)
    return u, synthetic.simulate_plant(tau_s, kappa, u)


@pytest.mark.parametrize("structure", ["arx", "oe", "armax", "bj"])
@pytest.mark.parametrize("tau_s,kappa", [(0.008, 0.45), (0.024, 0.77), (0.07, 1.6)])
def test_exact_recovery_first_order(structure, tau_s, kappa):
    u, y = _site(tau_s, kappa)
    m = sid.fit(y, u, structure, ts=TS)
    b0, b1, a = synthetic.exact_discrete_model(tau_s, kappa)
    den = np.convolve(m.A, m.F)
    np.testing.assert_allclose(den, [1.0, -a], atol=1e-9)
    np.testing.assert_allclose(m.B, [b0, b1], rtol=1e-7, atol=1e-11)
    assert m.tau_ms == pytest.approx(tau_s * 1e3, rel=1e-7)
    assert m.kappa == pytest.approx(kappa, rel=1e-7)
    assert m.bfr > 99.9999
    assert m.ic == "zero"


def _random_input(rng, n):
    # random multilevel steps, held 1..8 samples, starting from rest
    u = np.zeros(n)
    k = 5
    while k < n:
        h = int(rng.integers(1, 9))
        u[k : k + h] = rng.uniform(-1, 1)
        k += h
    return u


def test_exact_recovery_higher_order_oe_arx():
    rng = np.random.default_rng(3)
    u = _random_input(rng, 400)
    B = np.array([0.5, -0.3, 0.2])
    F = np.poly([0.9, 0.6 + 0.2j, 0.6 - 0.2j]).real  # third order, complex pair
    y = signal.lfilter(np.r_[0, 0, B], F, u)  # nk = 2
    m = sid.fit(y, u, "oe", nb=3, nf=3, nk=2, ts=TS)
    np.testing.assert_allclose(m.B, B, atol=1e-8)
    np.testing.assert_allclose(m.F, F, atol=1e-8)
    a = sid.fit(y, u, "arx", na=3, nb=3, nk=2, ts=TS)
    np.testing.assert_allclose(a.A, F, atol=1e-9)
    np.testing.assert_allclose(a.B, B, atol=1e-9)
    # dominant pole 0.9 -> tau = -ts / ln 0.9; static gain B(1)/F(1)
    assert m.tau_ms == pytest.approx(-1.0 / np.log(0.9), rel=1e-6)
    assert m.kappa == pytest.approx(B.sum() / F.sum(), rel=1e-7)


@pytest.mark.parametrize(
    "structure,orders",
    [
        ("armax", dict(na=2, nb=2, nc=2, nk=1)),
        ("bj", dict(nb=2, nc=2, nd=2, nf=2, nk=1)),
    ],
)
def test_exact_plant_recovery_higher_order_noise_free(structure, orders):
    rng = np.random.default_rng(4)
    u = _random_input(rng, 300)
    B = np.array([0.4, 0.25])
    F = np.poly([0.85, 0.5])
    y = signal.lfilter(np.r_[0, B], F, u)
    m = sid.fit(y, u, structure, ts=TS, **orders)
    np.testing.assert_allclose(np.convolve(m.A, m.F), F, atol=1e-7)
    np.testing.assert_allclose(m.B, B, atol=1e-7)


def test_bj_noise_model_recovered_on_long_record():
    rng = np.random.default_rng(5)
    n = 3000
    u = _random_input(rng, n)
    B, F = np.array([0.3, 0.2]), np.array([1.0, -0.9])
    C, D = np.array([1.0, 0.4]), np.array([1.0, -0.7])
    e = 0.1 * rng.standard_normal(n)
    y = signal.lfilter(np.r_[0, B], F, u) + signal.lfilter(C, D, e)
    m = sid.fit(y, u, "bj", ts=TS)
    sd = np.sqrt(np.diag(m.cov))
    truth = np.r_[B, C[1:], D[1:], F[1:]]
    z = (m.params - truth) / sd
    assert np.all(np.abs(z) < 4.0), z
    assert m.noise_variance == pytest.approx(0.01, rel=0.1)


def test_arx_equals_plain_least_squares():
    rng = np.random.default_rng(6)
    u, y = _site(0.03, 0.9)
    y = y + 0.3 * rng.standard_normal(y.size)
    m = sid.fit(y, u, "arx", na=2, nb=3, nk=1, ts=TS)
    n = y.size

    def lag(x, k):
        return np.r_[np.zeros(k), x[: n - k]]

    Phi = np.column_stack([-lag(y, 1), -lag(y, 2), lag(u, 1), lag(u, 2), lag(u, 3)])
    theta, *_ = np.linalg.lstsq(Phi, y, rcond=None)
    np.testing.assert_allclose(m.params, theta, rtol=1e-10, atol=1e-13)


def test_iv_consistent_where_arx_is_biased():
    rng = np.random.default_rng(7)
    n_sets, n = 40, 400
    U = np.stack([_random_input(rng, n) for _ in range(n_sets)])
    Y = signal.lfilter([0, 0.2], [1, -0.9], U, axis=1)
    Y = Y + signal.lfilter([1.0, 0.8], [1.0], 0.2 * rng.standard_normal(U.shape), axis=1)
    o = Orders(na=1, nb=1, nk=1)
    th_iv, ok = sid.arx.iv_stack(Y, U, o)
    th_ls, _ = sid.arx.arx_stack(Y, U, o)
    assert ok.all()
    err_iv = np.median(th_iv[:, 0] + 0.9)
    err_ls = np.median(th_ls[:, 0] + 0.9)
    assert abs(err_iv) < 0.01
    assert abs(err_ls) > 0.02 and abs(err_ls) > 5 * abs(err_iv)  # LS is biased


def _robust_se_of_median(x):
    return 1.2533 * 1.4826 * np.median(np.abs(x - np.median(x))) / np.sqrt(x.size)


def test_oe_and_bj_unbiased_arx_biased_on_coloured_noise():
    """The paper's argument against least squares, checked statistically.

    300 records of one site (tau 20 ms, kappa 0.7) with ARMA(1,1) noise of
    10 % of the signal.  OE and BJ: median relative errors of tau and kappa
    within 3.5 robust standard errors of zero.  ARX: tau lower than BJ's on
    significantly more than half of the records (sign test, z > 3) and its
    median error of tau below -3 %.  (Seeds 0-5 give sign-test z of 4.3-7.8
    and median ARX errors of -5 to -8 %.)
    """
    rng = np.random.default_rng(11)
    n_sets, tau, kappa = 300, 0.02, 0.7
    u = synthetic.two_level_input(30.0, 45.0)
    clean = synthetic.simulate_plant(tau, kappa, u)
    V = np.stack([synthetic.coloured_noise(u.size, rng, 0.1 * clean.std(), 0.3, -0.8) for _ in range(n_sets)])
    Y, U = clean + V, np.tile(u, (n_sets, 1))
    rel = {}
    for st in ("arx", "oe", "bj"):
        ms = sid.fit_stack(Y, U, st, ts=TS)
        rel[st] = np.array([[m.tau_ms / (tau * 1e3) - 1, m.kappa / kappa - 1] for m in ms])
    for st in ("oe", "bj"):
        for j in range(2):
            x = rel[st][:, j]
            assert abs(np.median(x)) < 3.5 * _robust_se_of_median(x), (st, j, np.median(x))
    lower = np.mean(rel["arx"][:, 0] < rel["bj"][:, 0])
    z = (lower - 0.5) / (0.5 / np.sqrt(n_sets))
    assert z > 3.0, (lower, z)
    assert np.median(rel["arx"][:, 0]) < -0.03


def test_initial_state_estimate():
    # the site is still warm from an earlier shot (laser off since): its
    # temperature x decays from x(-1 ms) = 5 degC, and y[k] = c x[k-1] is the
    # mean of the three OA samples of the millisecond before k
    tau, kappa = 0.02, 0.8
    u = synthetic.two_level_input(20.0, 40.0)
    y = synthetic.simulate_plant(tau, kappa, u)
    b0, b1, a = synthetic.exact_discrete_model(tau, kappa)
    c = np.mean(np.exp(-np.arange(1, 4) * TS / (3 * tau)))
    free = 5.0 * c * a ** np.arange(u.size)  # measured free response
    y = y + free
    for st in ("oe", "bj", "arx"):
        zero = sid.fit(y, u, st, ts=TS, ic="zero")
        est = sid.fit(y, u, st, ts=TS, ic="estimate")
        assert est.ic == "estimate" and zero.ic == "zero"
        assert est.tau_ms == pytest.approx(tau * 1e3, rel=1e-6), st
        assert est.kappa == pytest.approx(kappa, rel=1e-6), st
        if st != "arx":  # ARX reproduces a free response with its own pole anyway
            assert abs(zero.tau_ms / (tau * 1e3) - 1) > 1e-3, st
        assert est.bfr > 99.999


def test_to_control_and_simulate():
    control = pytest.importorskip("control")
    u, y = _site(0.025, 0.8)
    m = sid.fit(y, u, "bj", ts=TS)
    G = m.to_control()
    assert isinstance(G, control.TransferFunction)
    assert G.dt == TS
    assert control.dcgain(G) == pytest.approx(m.kappa, rel=1e-9)
    _, yr = control.forced_response(G, T=np.arange(u.size) * TS, U=u)
    np.testing.assert_allclose(yr, m.simulate(u), atol=1e-9)
    np.testing.assert_allclose(m.simulate(u), y, atol=1e-8)
    H = m.noise_to_control()
    assert H.dt == TS


@pytest.mark.parametrize(
    "orders,ic",
    [
        (Orders(0, 2, 1, 1, 1, 1), "zero"),
        (Orders(0, 2, 1, 1, 1, 1), "estimate"),
        (Orders(2, 3, 2, 1, 0, 2), "estimate"),
        (Orders(1, 2, 2, 2, 2, 1), "estimate"),
    ],
)
def test_analytic_jacobian_matches_finite_differences(orders, ic):
    sites = synthetic.generate(3, 2)
    Y = np.stack([s.delta_t_c for s in sites])
    U = np.stack([s.power_mw for s in sites])
    n = orders.n_params + sum(orders.ic_sizes(ic))
    th = np.random.default_rng(0).normal(0, 0.2, (3, n))
    e, cache = residuals(th, Y, U, orders, ic)
    J = jacobian(th, cache, orders, ic)
    Jn = np.zeros_like(J)
    h = 1e-6
    for j in range(n):
        tp, tm = th.copy(), th.copy()
        tp[:, j] += h
        tm[:, j] -= h
        Jn[:, :, j] = (residuals(tp, Y, U, orders, ic)[0] - residuals(tm, Y, U, orders, ic)[0]) / (2 * h)
    assert np.abs(J - Jn).max() <= 1e-7 * np.abs(Jn).max()


def test_vectorised_filter_matches_lfilter():
    rng = np.random.default_rng(1)
    n_sets = 12
    for order in (1, 2, 3):
        den = stabilize(np.hstack([np.ones((n_sets, 1)), rng.normal(0, 0.5, (n_sets, order))]))
        num = rng.normal(size=(n_sets, 3))
        x = rng.normal(size=(n_sets, 2, 60))
        got = lfilter_batch(num, den, x)
        want = np.stack([signal.lfilter(num[i], den[i], x[i], axis=-1) for i in range(n_sets)])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        assert np.all(max_root_modulus(den) < 1)


def test_flags_and_confidence_intervals():
    rng = np.random.default_rng(12)
    u, y = _site(0.02, 0.7)
    m = sid.fit(y + 0.05 * y.std() * rng.standard_normal(y.size), u, "bj", ts=TS)
    lo, hi = m.tau_ci_ms
    assert lo < m.tau_ms < hi and m.ok
    assert hi - lo == pytest.approx(2 * 1.96 * m.tau_std_ms)
    # Coverage of the nominal 95 % interval over seeded white-noise records
    # (the noise model of OE and BJ is then right): measured 92.5 % for both
    # with 200 records; 80 records here, so an honest band is [0.85, 1].
    for structure in ("oe", "bj"):
        cover = 0
        for _ in range(80):
            yn = y + 0.05 * y.std() * rng.standard_normal(y.size)
            lo, hi = sid.fit(yn, u, structure, ts=TS).tau_ci_ms
            cover += lo <= 20.0 <= hi
        assert 0.85 <= cover / 80 <= 1.0, (structure, cover)
    # a slow site seen for 40 ms with much noise: tau poorly determined, flagged
    u, y = _site(0.3, 1.0)
    m = sid.fit(y + 0.3 * y.std() * rng.standard_normal(y.size), u, "oe", ts=TS)
    assert any("tau" in f for f in m.flags)


def test_bad_orders_and_arguments():
    u, y = _site()
    with pytest.raises(ValueError, match="no order 'nf'"):
        sid.fit(y, u, "arx", nf=1)
    with pytest.raises(ValueError, match="unknown structure"):
        sid.fit(y, u, "nope")
    with pytest.raises(ValueError, match="ic must be"):
        sid.fit(y, u, "oe", ic="maybe")
