"""The control tick locked to the probe, end to end: the engine and the plant
as two processes over LCM udpm (ttl=0), with every pulse, with pulses lost,
and with the free-running clock for comparison."""

from __future__ import annotations

import time

import pytest
from retherm.aom_command_t import aom_command_t
from retherm.processes import ProcessGroup
from retherm.simulation import simulate_shot
from retherm.transport import EngineClient
from witnessed import shot

pytestmark = pytest.mark.lcm

TAU, KAPPA, AIM = 20.0, 0.553, 40.0


def treat(witness, tmp_path, url, config, engine_extra=(), plant_extra=(), shots=2, figures=None):
    """Engine and plant up, `shots` shots of 100 ms (each through the repeat rule, `figures` its timing
    figures); results, last status, logs."""
    with ProcessGroup(tmp_path) as group:
        group.start_engine(config, url, extra=["--status-hz", "50", *engine_extra])
        group.start_plant(TAU, KAPPA, url, extra=list(plant_extra))
        client = EngineClient(url)
        client.wait_for_status(5.0)
        time.sleep(0.2)
        results = []
        for _ in range(shots):
            results.append(shot(witness, client, AIM, 100.0, figures))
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


def test_every_step_of_a_shot_runs_on_the_last_pulse_of_its_millisecond(build_dir, lcm_url, tmp_path, config, witness):
    sim = simulate_shot(None, TAU, KAPPA, AIM, duration_ms=100.0).engine_metrics

    def locked(out):
        # Locked: the steps run on the probe's pulses; the backstop covers only pulses the host delayed by more
        # than 0.4 ms (none is lost here): a figure of the host's timing, measured again after a witnessed stall.
        t, n = out.timing, controlled_steps(out)
        assert t["steps_on_sample"] >= 0.95 * n, t
        # against lock-step: within 0.25 ms on 24 quiet shots of the paper's sites (bench_lcm_spread.py); 2x
        assert out.t_rise_ms == pytest.approx(sim.t_rise_ms, abs=0.5)

    results, status, logs = treat(witness, tmp_path, lcm_url, config, shots=3, figures=locked)
    for out in results:
        t = out.timing
        n = controlled_steps(out)
        assert t["steps_on_sample"] + t["steps_on_lost_pulse"] + t["steps_on_clock"] == n
        # The averaged samples are 2/3, 1/3 and 0 ms old at their pulse, plus
        # the transport: the mean age is at least the lock-step convention's.
        assert t["sample_age_mean_us"] >= 333.0 - 5.0, t
        assert 0.0 < t["sample_to_command_p50_us"] <= t["sample_to_command_p99_us"] <= t["sample_to_command_max_us"]
        assert 0.0 < t["arrival_to_command_p50_us"] <= t["sample_to_command_p50_us"]
    # The status carries the same since the engine started.
    assert status.timing.steps_on_sample >= sum(r.timing["steps_on_sample"] for r in results)
    assert "tick probe:" in logs["engine"]


def test_lost_last_pulses_are_stepped_by_the_backstop_clock(build_dir, lcm_url, tmp_path, config, witness):
    # Every third pulse is the last of its millisecond: each group loses it.
    sim = simulate_shot(None, TAU, KAPPA, AIM, duration_ms=100.0).engine_metrics

    def reaches(out):  # each step ran on the two pulses that came: the shot still reaches its aim
        assert out.t_rise_ms == pytest.approx(sim.t_rise_ms, abs=3.0)

    results, status, logs = treat(
        witness, tmp_path, lcm_url, config, plant_extra=["--drop-every", "3"], shots=1, figures=reaches
    )
    out = results[0]
    t = out.timing
    n = controlled_steps(out)
    assert t["steps_on_sample"] == 0, t
    assert t["steps_on_clock"] + t["steps_on_lost_pulse"] == n
    assert status.oa_lost > 0
    assert "probe pulses not published" in logs["plant"]


def test_an_occasional_lost_pulse_leaves_the_lock_in_place(build_dir, lcm_url, tmp_path, config, witness):
    def locked(out):  # one pulse in 7 is lost: a third of those is the last of its group
        assert out.timing["steps_on_sample"] >= 0.7 * controlled_steps(out), out.timing

    results, _, _ = treat(
        witness, tmp_path, lcm_url, config, plant_extra=["--drop-every", "7"], shots=1, figures=locked
    )
    out = results[0]
    t = out.timing
    n = controlled_steps(out)
    assert t["steps_on_clock"] + t["steps_on_lost_pulse"] >= 0.05 * n, t


def test_the_free_running_clock_never_steps_on_a_sample(build_dir, lcm_url, tmp_path, config, witness):
    results, status, logs = treat(witness, tmp_path, lcm_url, config, engine_extra=["--tick", "clock"], shots=1)
    out = results[0]
    assert out.timing["steps_on_sample"] == 0
    assert out.timing["steps_on_clock"] == controlled_steps(out)
    assert status.timing.steps_on_sample == 0
    assert "tick clock:" in logs["engine"]
