"""The band of sites (retherm.band): Eq. 4 in one place, the paper's Table 1 band, its grid and limits."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from retherm import _core, band, paper
from retherm.band import UncertaintySet
from retherm.campaign import sites
from retherm.sysid import population, synthetic

SLOPE, INTERCEPT, HALF_WIDTH = (
    paper.CORRELATION[k] for k in ("slope_c_per_mw_s", "intercept_c_per_mw", "band_c_per_mw")
)


def test_the_paper_band_is_table1_and_eq4():
    u = UncertaintySet.paper()
    assert (u.tau_min_ms, u.tau_max_ms) == paper.TAU_BAND_MS == (7.27, 77.65)
    assert (u.kappa_min, u.kappa_max) == paper.KAPPA_BAND_C_PER_MW == (0.33, 1.86)
    assert (u.slope_per_s, u.intercept, u.band) == (SLOPE, INTERCEPT, HALF_WIDTH) == (17.33, 0.36, 0.2)
    assert u.sha256 == "" and "paper" in u.source


def test_centre_kappa_is_eq4():
    u = UncertaintySet.paper()
    tau_ms = np.array([7.27, 20.0, 23.94, 77.65])
    np.testing.assert_allclose(u.centre_kappa(tau_ms), 17.33 * tau_ms / 1000 + 0.36, rtol=1e-15)
    assert u.centre_kappa(20.0) == pytest.approx(17.33 * 0.02 + 0.36)
    # in seconds: the same line, the slope applied to tau_s as it is
    tau_s = tau_ms * 1e-3
    assert np.array_equal(u.centre_kappa(tau_s=tau_s), SLOPE * tau_s + INTERCEPT)
    np.testing.assert_allclose(u.centre_kappa(tau_s=tau_s), u.centre_kappa(tau_ms), rtol=1e-15)
    # another band: its own line, not the paper's
    other = UncertaintySet(8.0, 70.0, 0.4, 1.7, 10.0, 0.5, 0.3)
    assert other.centre_kappa(40.0) == pytest.approx(10.0 * 0.04 + 0.5)
    for bad in ({}, {"tau_ms": 1.0, "tau_s": 1e-3}):
        with pytest.raises(TypeError, match="exactly one of tau_ms and tau_s"):
            u.centre_kappa(**bad)


def test_the_limits_are_eq4_plus_minus_the_band_clipped():
    u = UncertaintySet.paper()
    tau = np.linspace(u.tau_min_ms, u.tau_max_ms, 301)
    centre = SLOPE * tau * 1e-3 + INTERCEPT
    lo, hi = u.kappa_limits(tau)
    assert np.array_equal(lo, np.maximum(centre - HALF_WIDTH, u.kappa_min))
    assert np.array_equal(hi, np.minimum(centre + HALF_WIDTH, u.kappa_max))
    # outside the tau range: the edges' limits
    lo_out, hi_out = u.kappa_limits(np.array([1.0, 500.0]))
    assert np.array_equal(lo_out, lo[[0, -1]]) and np.array_equal(hi_out, hi[[0, -1]])
    assert np.array_equal(u.kappa(tau, 0.0), lo) and np.array_equal(u.kappa(tau, 1.0), hi)
    assert np.array_equal(u.kappa(tau, 0.5), lo + 0.5 * (hi - lo))


@pytest.mark.parametrize("n_tau, n_kappa, log_tau", [(41, 5, True), (17, 3, False), (6, 1, True)])
def test_the_grid_spans_the_band(n_tau, n_kappa, log_tau):
    u = UncertaintySet.paper()
    tau, kappa = u.grid(n_tau, n_kappa, log_tau)
    spaced = np.geomspace if log_tau else np.linspace
    taus = spaced(u.tau_min_ms, u.tau_max_ms, n_tau)
    assert tau.shape == kappa.shape == (n_tau * n_kappa,)
    assert np.array_equal(tau, np.repeat(taus, n_kappa))
    lo, hi = u.kappa_limits(tau)
    s = np.tile(np.linspace(0.0, 1.0, n_kappa) if n_kappa > 1 else [0.5], n_tau)
    assert np.array_equal(kappa, lo + s * (hi - lo))
    assert np.all((lo <= kappa) & (kappa <= hi))


def test_corners_and_polygon():
    u = UncertaintySet.paper()
    tau, kappa = u.corners()
    assert np.array_equal(tau, [7.27, 7.27, 77.65, 77.65, np.sqrt(7.27 * 77.65)])
    lo, hi = u.kappa_limits(tau)
    assert np.array_equal(kappa[:4], [lo[0], hi[1], lo[2], hi[3]])
    assert kappa[0] == 0.33 and kappa[3] == 1.86  # clipped to Table 1's kappa range at both ends
    px, py = u.polygon(50)
    t = np.linspace(7.27, 77.65, 50)
    lo, hi = u.kappa_limits(t)
    assert np.array_equal(px, np.r_[t, t[::-1], t[:1]]) and np.array_equal(py, np.r_[lo, hi[::-1], lo[:1]])


def test_the_two_key_sets_translate_in_one_place():
    assert band.PAPER_CORRELATION == {"slope_per_s": 17.33, "intercept": 0.36, "band": 0.2}
    assert list(band.PAPER_CORRELATION) == ["slope_per_s", "intercept", "band"]  # the order identify writes
    assert population.PAPER_CORRELATION == band.PAPER_CORRELATION
    assert band.correlation_to_config_keys(band.PAPER_CORRELATION) == paper.CORRELATION
    u = UncertaintySet(8.0, 70.0, 0.4, 1.7, 10.0, 0.5, 0.3)
    assert u.correlation() == {"slope_per_s": 10.0, "intercept": 0.5, "band": 0.3}
    cfg = u.config_correlation()
    assert cfg == {"slope_c_per_mw_s": 10.0, "intercept_c_per_mw": 0.5, "band_c_per_mw": 0.3}
    mb = _core.EngineConfig().model_based  # the config's own field names
    for key in cfg:
        assert hasattr(mb, key), key


def test_the_error_is_one_class_everywhere():
    import retherm.synthesis as syn
    from retherm.synthesis import errors, uncertainty

    assert band.UncertaintySetError is syn.UncertaintySetError is errors.UncertaintySetError
    assert uncertainty.UncertaintySetError is band.UncertaintySetError
    assert syn.UncertaintySet is uncertainty.UncertaintySet is UncertaintySet
    with pytest.raises(syn.UncertaintySetError, match="leaves"):
        UncertaintySet(7.0, 80.0, 0.33, 0.5, 17.33, 0.36, 0.05)


def test_paper_band_sites_are_eq4_draws_as_before():
    for n, seed in ((1, 0), (500, 2), (37, 12345)):
        got = sites.paper_band_sites(n, seed)
        rng = np.random.default_rng(seed)  # the draws, in their order, and Eq. 4 in the arithmetic it had
        tau = rng.uniform(7.27, 77.65, n)
        kappa = np.clip(17.33 * tau * 1e-3 + 0.36 + rng.uniform(-0.2, 0.2, n), 0.33, 1.86)
        assert np.array_equal([s.tau_ms for s in got], tau)
        assert np.array_equal([s.kappa_c_per_mw for s in got], kappa)


def test_draw_sites_are_eq4_draws_as_before():
    for n, seed, scatter in ((1, 0, 0.07), (528, 1, 0.07), (200, 3, 0.1)):
        tau, kappa = synthetic.draw_sites(n, np.random.default_rng(seed), scatter)
        rng = np.random.default_rng(seed)
        mean, std = 23.94e-3, 13.81e-3
        s2 = np.log1p((std / mean) ** 2)
        want = []
        while len(want) < n:
            cand = rng.lognormal(np.log(mean) - s2 / 2, np.sqrt(s2), size=2 * (n - len(want)))
            want += list(cand[(cand >= 6e-3) & (cand <= 80e-3)][: n - len(want)])
        r = np.clip(rng.normal(0.0, scatter, n), -0.2, 0.2)
        assert np.array_equal(tau, want)
        assert np.array_equal(kappa, np.maximum(17.33 * tau + 0.36 + r, 0.25))


def test_the_band_imports_neither_synthesis_nor_sysid():
    code = (
        "import sys, retherm.band; "
        "print(sorted(m for m in sys.modules if m.startswith(('retherm.sysid', 'retherm.synthesis', 'scipy'))))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip() == "[]"
