"""Batched H-infinity evaluation against SLICOT ab13dd, and the paper's worst-case gamma."""

import numpy as np
import pytest
from retherm.synthesis import PAPER_PID, LoopFamily, UncertaintySet, UnstableLoopError, hinfnorm_slicot, ss_peak_gains


def _random_stable(rng, n_sys, n, m, p):
    a = rng.standard_normal((n_sys, n, n))
    rho = np.max(np.abs(np.linalg.eigvals(a)), axis=1)
    target = rng.uniform(0.3, 0.995, n_sys)
    a *= (target / rho)[:, None, None]
    b = rng.standard_normal((n_sys, n, m))
    c = rng.standard_normal((n_sys, p, n))
    d = rng.standard_normal((n_sys, p, m)) * rng.integers(0, 2, (n_sys, 1, 1))
    return a, b, c, d


@pytest.mark.parametrize("n,m,p", [(1, 1, 1), (3, 1, 2), (5, 2, 2), (8, 3, 1)])
def test_batched_norm_matches_ab13dd_on_random_stable_systems(n, m, p):
    rng = np.random.default_rng(100 + 10 * n + m + p)
    a, b, c, d = _random_stable(rng, 25, n, m, p)
    g, w = ss_peak_gains(a, b, c, d)
    for i in range(a.shape[0]):
        ref, w_ref = hinfnorm_slicot((a[i], b[i], c[i], d[i]))
        assert g[i] == pytest.approx(ref, rel=1e-8)
        # the batched peak frequency attains the norm (frequencies of flat peaks may differ)
        z = np.exp(1j * w[i])
        h = c[i] @ np.linalg.solve(z * np.eye(n) - a[i], b[i]) + d[i]
        assert np.linalg.svd(h, compute_uv=False)[0] == pytest.approx(ref, rel=1e-8)


def test_batched_norm_catches_a_lightly_damped_resonance():
    # a pole pair at radius 0.99999: a peak far narrower than the grid spacing
    r, th = 0.99999, 1.234
    a = np.array([[[2 * r * np.cos(th), -r * r], [1.0, 0.0]]])
    b, c, d = np.array([[[1.0], [0.0]]]), np.array([[[0.0, 1.0]]]), np.zeros((1, 1, 1))
    g, _ = ss_peak_gains(a, b, c, d)
    ref, _ = hinfnorm_slicot((a[0], b[0], c[0], d[0]))
    assert ref > 1e4
    assert g[0] == pytest.approx(ref, rel=1e-8)


def test_slicot_refuses_unstable():
    with pytest.raises(UnstableLoopError):
        hinfnorm_slicot((np.array([[1.01]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))))


@pytest.mark.parametrize("channels", ["d", "rd"])
def test_family_norm_matches_ab13dd_on_the_paper_loop(channels):
    uset = UncertaintySet.paper()
    tau, kap = uset.grid(8, 3)
    fam = LoopFamily(tau, kap, channels=channels)
    g, w = fam.norms(PAPER_PID)
    for i in range(len(fam)):
        ref, _ = hinfnorm_slicot(fam.state_space(i, PAPER_PID))
        assert g[i] == pytest.approx(ref, rel=1e-8)


def test_paper_pid_worst_case_gamma():
    # reading: output disturbance, e = W_R r - y, index ||[W_K KS; W_S S]||_inf (docs/synthesis.md)
    from retherm.synthesis.robust import worst_case

    wc = worst_case(PAPER_PID, UncertaintySet.paper())
    assert wc.gamma == pytest.approx(5.258, abs=1e-3)
    assert wc.w_rad_per_sample / 1e-3 == pytest.approx(2830, rel=0.01)
    fam = LoopFamily([wc.tau_ms], [wc.kappa])
    ref, _ = hinfnorm_slicot(fam.state_space(0, PAPER_PID))
    assert wc.gamma == pytest.approx(ref, rel=1e-8)
    # the whole [r, d] channel is larger (|W_R| ~ 1 at low frequency)
    wc_rd = worst_case(PAPER_PID, UncertaintySet.paper(), channels="rd")
    assert wc_rd.gamma > wc.gamma * 1.1


def test_unstable_scenario_gives_infinite_peak():
    from retherm.synthesis.pid import Pid

    fam = LoopFamily([7.27, 50.0], [0.5, 1.2])
    vals, _ = fam.peaks(Pid(300.0, 5e-3, 0.0))
    assert np.all(np.isinf(vals[:, 0]))
    assert np.all(fam.spectral_radius(Pid(300.0, 5e-3, 0.0)) > 1.0)
