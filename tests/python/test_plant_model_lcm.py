"""One plant model: retherm-plant over LCM and the simulation treat the same site, deviations from the paper's
first-order model included (plant::HeatedSite: a slow second mode, a delivered power off by a factor), so a
campaign in simulation and one over LCM are judged on the same physics. A PID shot over LCM at such a site
against SimulateShot of the same site with the shot's own dead time: the rise, the overshoot and the exact true
peak (the plant's plant_truth_t) agree."""

from __future__ import annotations

import time

import pytest
import retherm._core as core
from retherm.processes import ProcessGroup
from retherm.simulation import simulate_shot
from retherm.transport import EngineClient
from witnessed import shot

pytestmark = pytest.mark.lcm

TAU_MS, KAPPA, AIM_C, DURATION_MS, START_C = 20.0, 0.553, 40.0, 150.0, 20.0
DEVIATION = {"slow_mode_fraction": 0.3, "slow_mode_tau_factor": 10.0, "power_scale": 0.85}
# test_integration_lcm's tolerances for a first-order site (benchmarks/bench_lcm_spread.py: 0.037 ms, 0.072
# points at the shot's dead time), and the true peak to 0.05 degC.
RISE_TOL_MS, M_TOL_PCT, PEAK_TOL_C = 0.15, 0.25, 0.05


def simulated(cfg, dead_time_us: float, deviation: dict):
    o = core.ShotSimulationOptions()
    o.actuation_delay_us = dead_time_us
    for k, v in deviation.items():
        setattr(o, k, v)
    return simulate_shot(cfg, TAU_MS, KAPPA, AIM_C, duration_ms=DURATION_MS, room_c=START_C, options=o)


def test_the_deviations_matter_more_than_the_tolerances():
    """Without this the comparison over LCM below would show nothing: the deviated site's shot differs from
    the first-order site's by several times each tolerance."""
    cfg = core.LoadEngineConfigFile("config/paper_pid.toml")
    plain, deviated = simulated(cfg, 200.0, {}), simulated(cfg, 200.0, DEVIATION)
    assert abs(plain.engine_metrics.t_rise_ms - deviated.engine_metrics.t_rise_ms) > 5 * RISE_TOL_MS
    assert abs(plain.true_peak_c - deviated.true_peak_c) > 5 * PEAK_TOL_C


def test_retherm_plant_treats_the_simulations_site(build_dir, lcm_url, tmp_path, config, witness):
    cfg = core.LoadEngineConfigFile(str(config))
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in DEVIATION.items()]

    def figures(a):
        out, truth_max_c = a
        sim = simulated(cfg, float(out.dead_time.get("mean_us", float("nan"))), DEVIATION)
        m = sim.engine_metrics
        assert out.t_rise_ms == pytest.approx(m.t_rise_ms, abs=RISE_TOL_MS), (out.dead_time, out.timing)
        assert truth_max_c == pytest.approx(sim.true_peak_c, abs=PEAK_TOL_C), out.dead_time
        # M against the simulation over the dead times the shot measured (its window's min..p99): M moves 0.14
        # points per 100 us of dead time here, and is decided by the few steps around the peak. At the window's
        # mean, 12 runs agreed to -0.057..+0.047 points; one run of `make stress` was 0.31 over (9.23 against
        # 8.93, mean 304 us) with its rise and peak within and the witness's worst wake-up 335 us late, below
        # its 0.5 ms threshold: the simulation at 520 us gives that M.
        lo = simulated(cfg, float(out.dead_time["min_us"]), DEVIATION).engine_metrics.overshoot_pct
        hi = simulated(cfg, float(out.dead_time["p99_us"]), DEVIATION).engine_metrics.overshoot_pct
        assert min(lo, hi) - M_TOL_PCT <= out.overshoot_pct <= max(lo, hi) + M_TOL_PCT, (lo, hi, out.dead_time)

    with ProcessGroup(tmp_path) as group:
        group.start_engine(config, lcm_url)
        group.start_plant(TAU_MS, KAPPA, lcm_url, room_c=START_C, extra=[*flags, "--publish-truth"])
        client = EngineClient(lcm_url)
        client.wait_for_status(5.0)
        time.sleep(0.1)
        outcomes = []

        def figures_with_truth(out):
            try:
                figures((out, client.truth_max_c))
            finally:
                client.truth_reset()  # the next attempt's peak is its own

        client.truth_reset()
        shot(witness, client, AIM_C, DURATION_MS, figures_with_truth, outcomes=outcomes, shot_id=21)
        codes = group.close()
    assert codes == {"plant": 0, "engine": 0}
    assert outcomes and outcomes[-1].outcome == "DONE"
