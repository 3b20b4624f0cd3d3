"""Noise-free closed-loop shots through the engine code reproduce the paper's
simulated cases and the independent reproduction of its controller
(retherm.paper)."""

from __future__ import annotations

import numpy as np
import pytest
import retherm as rt
from retherm.metrics import shot_metrics
from retherm.paper import (
    REPRODUCTION_PID,
    REPRODUCTION_PID_NO_PREFILTER,
    REPRODUCTION_WORST_OVERSHOOT,
    REPRODUCTION_WORST_RISE,
)
from retherm.simulation import PAPER_CASES, simulate_shot


@pytest.fixture()
def config():
    return rt.LoadEngineConfigFile("config/paper_pid.toml")


@pytest.mark.parametrize(("tau", "kappa", "aim"), PAPER_CASES)
def test_paper_sites_reproduce_the_reference(config, tau, kappa, aim):
    s = simulate_shot(config, tau, kappa, aim, duration_ms=200.0)
    rise, m, ratio = REPRODUCTION_PID[aim]
    assert s.fault == rt.Fault.kNone
    assert s.true_metrics.t_rise_ms == pytest.approx(rise, abs=0.1)
    assert s.true_metrics.overshoot_pct == pytest.approx(m, abs=0.1)
    assert s.true_metrics.t_ratio_pct == pytest.approx(ratio, abs=0.1)
    # The engine's own metrics are on the averaged OA temperature, whose samples
    # are on average 1/3 ms old: the same shot, a third of a millisecond later.
    assert s.engine_metrics.t_rise_ms - s.true_metrics.t_rise_ms == pytest.approx(1 / 3, abs=0.05)
    assert s.engine_metrics.overshoot_pct == pytest.approx(s.true_metrics.overshoot_pct, abs=0.05)
    assert s.power_mw.max() <= 120.0 and s.power_mw.min() >= 0.0


def test_without_prefilter_faster_but_more_overshoot(config):
    """The reproduction: without W_R, rise 12.1/16.0/18.0 ms but M 8.2/10.6/8.3 %."""
    pf = config.prefilter
    pf.num, pf.den = [1.0], [1.0]
    config.prefilter = pf
    want = REPRODUCTION_PID_NO_PREFILTER
    for tau, kappa, aim in PAPER_CASES:
        s = simulate_shot(config, tau, kappa, aim, duration_ms=200.0)
        assert s.true_metrics.t_rise_ms == pytest.approx(want[aim][0], abs=0.15)
        assert s.true_metrics.overshoot_pct == pytest.approx(want[aim][1], abs=0.15)


def test_band_worst_cases_of_the_paper_pid(config):
    """The reproduction: worst rise 45.5 ms at (7.3 ms, 0.33), worst M 22.5 % at (77.6 ms, 1.51, 50 degC)."""
    rows = rt.SimulateShotMetrics(config, [7.27, 77.65], [0.33, 1.51], [50.0, 50.0], 200.0)
    cols = list(rt.SHOT_METRICS_COLUMNS)
    assert rows[0, cols.index("true_t_rise_ms")] == pytest.approx(REPRODUCTION_WORST_RISE[0], abs=0.1)
    assert rows[1, cols.index("true_overshoot_pct")] == pytest.approx(REPRODUCTION_WORST_OVERSHOOT[0], abs=0.1)
    assert (rows[:, cols.index("fault")] == 0).all()


def test_batched_metrics_equal_single_shots(config):
    taus, kappas, aims = [22.0, 40.0, 9.0], [0.837, 1.0, 0.4], [30.0, 45.0, 50.0]
    rows = rt.SimulateShotMetrics(config, taus, kappas, aims, 150.0)
    for i in range(3):
        s = simulate_shot(config, taus[i], kappas[i], aims[i], duration_ms=150.0)
        assert rows[i, 0] == pytest.approx(s.engine_metrics.t_rise_ms, abs=1e-9)
        assert rows[i, 1] == pytest.approx(s.engine_metrics.overshoot_pct, abs=1e-9)
        assert rows[i, 5] == pytest.approx(s.true_metrics.t_rise_ms, abs=1e-6)


def test_python_metrics_equal_the_engine_online_metrics(config):
    s = simulate_shot(config, 20.0, 0.553, 40.0, duration_ms=200.0)
    ctl = s.state == int(rt.EngineState.kControlling)
    m = shot_metrics(s.t_ms[ctl], s.measured_temperature_c[ctl], 40.0)
    assert m.t_rise_ms == pytest.approx(s.engine_metrics.t_rise_ms, abs=1e-9)
    assert m.overshoot_pct == pytest.approx(s.engine_metrics.overshoot_pct, abs=1e-9)
    assert m.t_ratio_pct == pytest.approx(s.engine_metrics.t_ratio_pct, abs=1e-9)
    assert np.isfinite(m.m_fit_pct) and 0 < m.m_fit_pct < m.overshoot_pct + 1.0


def test_noise_is_reproducible_and_the_engine_stays_in_limits(config):
    a = simulate_shot(config, 15.0, 0.416, 50.0, noise_c=0.5, energy_jitter_rel=0.02, seed=3)
    b = simulate_shot(config, 15.0, 0.416, 50.0, noise_c=0.5, energy_jitter_rel=0.02, seed=3)
    c = simulate_shot(config, 15.0, 0.416, 50.0, noise_c=0.5, energy_jitter_rel=0.02, seed=4)
    np.testing.assert_array_equal(a.power_mw, b.power_mw)
    assert not np.array_equal(a.power_mw, c.power_mw)
    assert a.fault == rt.Fault.kNone
    assert 0.0 <= a.power_mw.min() and a.power_mw.max() <= 120.0


def test_power_limit_is_active_on_a_weak_site(config):
    """A weakly absorbing site at 50 degC asks for more than 120 mW for a while:
    the clamp holds and the anti-windup keeps the response sane (paper, Fig. 9)."""
    s = simulate_shot(config, 15.0, 0.30, 50.0, duration_ms=200.0)
    assert s.power_mw.max() == 120.0
    assert (s.power_mw == 120.0).sum() >= 5  # the limit was active for several ms
    assert np.isfinite(s.true_metrics.t_rise_ms)
    assert s.true_metrics.overshoot_pct < 8.0


def test_trace_is_uniform_from_calibration_to_done(config):
    r = rt.SimulateShot(config, rt.ThermalSiteParams(20.0, 0.5, 20.0), rt.OaProbeParams(), rt.ShotRequest(1, 40, 50))
    tr = r.record.trace
    np.testing.assert_array_equal(np.diff(tr["t_ms"]), 1.0)
    assert tr["t_ms"][0] < 0 and tr["t_ms"][-1] == 50.0
    assert tr["state"][-1] == int(rt.EngineState.kDone) and tr["power_mw"][-1] == 0.0
    assert (tr["state"][tr["t_ms"] < 0] == int(rt.EngineState.kCalibrating)).all()


def test_batched_t95_equals_the_trace(config):
    """The true_t95_ms column: the first control instant at 95 % of the rise."""
    rows = rt.SimulateShotMetrics(config, [22.0, 7.27], [0.837, 0.33], [30.0, 50.0], 200.0)
    col = list(rt.SHOT_METRICS_COLUMNS).index("true_t95_ms")
    for i, (tau, kappa, aim) in enumerate([(22.0, 0.837, 30.0), (7.27, 0.33, 50.0)]):
        s = simulate_shot(config, tau, kappa, aim, duration_ms=200.0)
        ctl = s.state == int(rt.EngineState.kControlling)
        t, y = s.t_ms[ctl], s.true_temperature_c[ctl]
        assert rows[i, col] == pytest.approx(t[np.argmax(y >= 20.0 + 0.95 * (aim - 20.0))], abs=1e-9)
