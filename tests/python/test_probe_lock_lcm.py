"""The control tick locked to the probe, end to end: the engine and the plant
as two processes over LCM udpm (ttl=0), with every pulse, with pulses lost,
and with the free-running clock for comparison."""

from __future__ import annotations

import time

import pytest
from conftest import shot_despite_host_stalls
from retherm.aom_command_t import aom_command_t
from retherm.processes import ProcessGroup
from retherm.simulation import simulate_shot
from retherm.transport import EngineClient

pytestmark = pytest.mark.lcm

TAU, KAPPA, AIM = 20.0, 0.553, 40.0


def treat(tmp_path, url, config, engine_extra=(), plant_extra=(), shots=2):
    """Engine and plant up, `shots` shots of 100 ms; results, last status, logs."""
    with ProcessGroup(tmp_path) as group:
        group.start_engine(config, url, extra=["--status-hz", "50", *engine_extra])
        group.start_plant(TAU, KAPPA, url, extra=list(plant_extra))
        client = EngineClient(url)
        client.wait_for_status(5.0)
        time.sleep(0.2)
        results = []
        for _ in range(shots):
            results.append(shot_despite_host_stalls(client, AIM, 100.0))
            client.reset()
            time.sleep(0.2)
        client.spin(0.1)
        status = client.status
        codes = group.close()
    logs = {p.stem: p.read_text() for p in tmp_path.glob("*.log")}
    assert codes == {"plant": 0, "engine": 0}, logs
    return results, status, logs


def controlled_steps(out):
    return int((out.trace["state"] == aom_command_t.STATE_CONTROLLING).sum())


def test_every_step_of_a_shot_runs_on_the_last_pulse_of_its_millisecond(build_dir, lcm_url, tmp_path, config):
    results, status, logs = treat(tmp_path, lcm_url, config, shots=3)
    sim = simulate_shot(None, TAU, KAPPA, AIM, duration_ms=100.0).engine_metrics
    on_sample = []
    for out in results:
        assert out.outcome == "DONE", out.reason
        t = out.timing
        n = controlled_steps(out)
        assert t["steps_on_sample"] + t["steps_on_lost_pulse"] + t["steps_on_clock"] == n
        # Locked: the steps run on the probe's pulses; the backstop covers
        # only pulses the host delayed by more than 0.4 ms (none is lost here).
        assert t["steps_on_sample"] >= 0.5 * n, t
        on_sample.append(t["steps_on_sample"] / n)
        # The averaged samples are 2/3, 1/3 and 0 ms old at their pulse, plus
        # the transport: the mean age is at least the lock-step convention's.
        assert t["sample_age_mean_us"] >= 333.0 - 5.0, t
        assert 0.0 < t["sample_to_command_p50_us"] <= t["sample_to_command_p99_us"] <= t["sample_to_command_max_us"]
        assert 0.0 < t["arrival_to_command_p50_us"] <= t["sample_to_command_p50_us"]
        assert out.t_rise_ms == pytest.approx(sim.t_rise_ms, abs=2.0)
    # A host stall can delay pulses in one shot, not in every shot.
    assert max(on_sample) >= 0.95, on_sample
    # The status carries the same since the engine started.
    assert status.timing.steps_on_sample >= sum(r.timing["steps_on_sample"] for r in results)
    assert "tick probe:" in logs["engine"]


def test_lost_last_pulses_are_stepped_by_the_backstop_clock(build_dir, lcm_url, tmp_path, config):
    # Every third pulse is the last of its millisecond: each group loses it.
    results, status, logs = treat(tmp_path, lcm_url, config, plant_extra=["--drop-every", "3"], shots=1)
    out = results[0]
    assert out.outcome == "DONE", out.reason
    t = out.timing
    n = controlled_steps(out)
    assert t["steps_on_sample"] == 0, t
    assert t["steps_on_clock"] + t["steps_on_lost_pulse"] == n
    # Each step ran on the two pulses that came: the shot still reaches its aim.
    sim = simulate_shot(None, TAU, KAPPA, AIM, duration_ms=100.0).engine_metrics
    assert out.t_rise_ms == pytest.approx(sim.t_rise_ms, abs=3.0)
    assert status.oa_lost > 0
    assert "probe pulses not published" in logs["plant"]


def test_an_occasional_lost_pulse_leaves_the_lock_in_place(build_dir, lcm_url, tmp_path, config):
    results, _, _ = treat(tmp_path, lcm_url, config, plant_extra=["--drop-every", "7"], shots=1)
    out = results[0]
    assert out.outcome == "DONE", out.reason
    t = out.timing
    n = controlled_steps(out)
    # One pulse in 7 is lost: a third of those is the last of its group.
    assert t["steps_on_sample"] >= 0.7 * n, t
    assert t["steps_on_clock"] + t["steps_on_lost_pulse"] >= 0.05 * n, t


def test_the_free_running_clock_never_steps_on_a_sample(build_dir, lcm_url, tmp_path, config):
    results, status, logs = treat(tmp_path, lcm_url, config, engine_extra=["--tick", "clock"], shots=1)
    out = results[0]
    assert out.outcome == "DONE", out.reason
    assert out.timing["steps_on_sample"] == 0
    assert out.timing["steps_on_clock"] == controlled_steps(out)
    assert status.timing.steps_on_sample == 0
    assert "tick clock:" in logs["engine"]
