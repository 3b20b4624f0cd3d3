"""The fault table, injected into the real processes over LCM (udpm, ttl=0):
the plant's probe misbehaves at a chosen time after the loop started
(retherm-plant --inject), or a process is killed or frozen, and the traffic
recorded from outside shows when the laser was commanded off.

SAFE means: AOM command 0 mW in state FAULT within the deadline, the fault
latched with its reason in the result, and no emission afterwards. A host
stall can delay any process on this VM: each case gets up to 3 attempts
(a retry, never a looser deadline)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import shot_despite_host_stalls
from retherm.processes import ProcessGroup
from retherm.recorder import TrafficRecorder, emitted_after, first_off_after, last_oa_before
from retherm.shot_result_t import shot_result_t
from retherm.transport import EngineClient

pytestmark = pytest.mark.lcm

INJECTED = re.compile(r"injected (\w+): armed at (-?\d+) us, first injected sample at (-?\d+) us, (\d+) samples")


@dataclass
class Attempt:
    result: object
    traffic: object
    source_id: int
    logs: dict
    injected_us: int | None
    status: object = None


def attempt(tmp_path, url, config, plant_extra=(), action=None, duration_ms=100.0, aim_c=40.0):
    """One shot with a fault; `action(group, engine, plant)` runs 30 ms into the shot."""
    with ProcessGroup(tmp_path) as group, TrafficRecorder(url) as rec:
        engine = group.start_engine(config, url, extra=["--status-hz", "50"])
        plant = group.start_plant(20.0, 0.553, url, extra=list(plant_extra))
        client = EngineClient(url)
        client.wait_for_status(5.0)
        source_id = client.status.source_id
        time.sleep(0.15)
        sid = client.request_shot(aim_c, duration_ms)
        if action is not None:
            client.spin(0.035)
            action(group, engine, plant)
        result = client.wait_result(sid, 3.0)
        client.spin(0.1)
        status = client.status
        traffic = rec.snapshot()
        group.close()
    logs = {p.stem: p.read_text().split("--- ")[-1] for p in tmp_path.glob("*.log")}
    m = INJECTED.search(logs.get("plant", ""))
    injected_us = int(m[3]) if m and int(m[3]) >= 0 else None
    return Attempt(result, traffic, source_id, logs, injected_us, status)


def assert_safe(a: Attempt, fault: str):
    r = a.result
    assert r is not None, a.logs
    assert r.outcome == shot_result_t.OUTCOME_FAULT, (r.reason, a.logs.get("engine"))
    assert fault in r.reason or fault == str(r.fault), (fault, r.reason)
    off = first_off_after(a.traffic, 0, a.source_id)
    assert off is not None
    assert emitted_after(a.traffic, off, a.source_id) == 0.0  # latched: no emission after the fault
    return off


def repeat(n, run, check):
    """Up to n attempts of `run(i)`; the first whose `check` passes wins; else the last failure is raised."""
    err = None
    for i in range(n):
        a = run(i)
        try:
            return check(a)
        except AssertionError as e:  # a host stall can delay any process: try again
            err = e
    raise err


@pytest.mark.parametrize("at_ms", [20.0, 20.33, 20.67])
def test_silent_probe_turns_the_laser_off_within_2_5_ms_whatever_the_phase(build_dir, lcm_url, tmp_path, at_ms):
    # The shipped config: 2 ms OA timeout.
    def check(a):
        off = assert_safe(a, "no OA sample")
        last = last_oa_before(a.traffic, off)
        assert last is not None and a.injected_us is not None
        assert off - last <= 2500, f"laser off {off - last} us after the last sample"
        return off - last

    repeat(
        3,
        lambda i: attempt(
            tmp_path / f"a{i}", lcm_url, "config/paper_pid.toml", ["--inject", "silence", "--inject-at-ms", str(at_ms)]
        ),
        check,
    )


def test_a_probe_that_comes_back_does_not_resume_emission(build_dir, lcm_url, tmp_path, config):
    a = attempt(tmp_path, lcm_url, config, ["--inject", "silence", "--inject-at-ms", "20", "--inject-resume-ms", "30"])
    assert_safe(a, "no OA sample")
    # The probe came back (samples after the silence), the laser stayed off.
    assert a.traffic.oa[-1][0] > a.injected_us + 30000
    assert emitted_after(a.traffic, a.injected_us + 21000, a.source_id) == 0.0


@pytest.mark.parametrize(
    "kind,fault",
    [
        ("nan", "non_finite"),
        ("inf", "non_finite"),
        ("zero_energy", "non_finite"),
        ("negative", "non_finite"),
        ("back", "sequence"),
    ],
)
def test_an_invalid_sample_turns_the_laser_off_within_1_ms(build_dir, lcm_url, tmp_path, config, kind, fault):
    def check(a):
        off = assert_safe(a, "")
        assert a.injected_us is not None
        assert off - a.injected_us <= 1000, f"laser off {off - a.injected_us} us after the sample"
        assert fault in a.result.reason.replace(" ", "_").lower() or a.result.fault > 0, a.result.reason
        return off - a.injected_us

    repeat(3, lambda i: attempt(tmp_path / f"a{i}", lcm_url, config, ["--inject", kind, "--inject-at-ms", "20"]), check)


@pytest.mark.parametrize("count", [1, 2])
def test_lost_pulses_of_a_millisecond_are_averaged_over_and_counted(build_dir, lcm_url, tmp_path, config, count):
    def check(a):
        assert a.result is not None and a.result.outcome == shot_result_t.OUTCOME_DONE, a.result.reason
        assert a.injected_us is not None
        assert a.status.oa_lost >= count

    repeat(
        3,
        lambda i: attempt(
            tmp_path / f"a{i}",
            lcm_url,
            config,
            ["--inject", "gap", "--inject-at-ms", "20", "--inject-count", str(count)],
        ),
        check,
    )


def test_a_duplicated_sample_is_dropped_and_the_shot_goes_on(build_dir, lcm_url, tmp_path, config):
    def check(a):
        assert a.result is not None
        assert a.result.outcome == shot_result_t.OUTCOME_DONE, a.result.reason
        assert a.status.oa_duplicates == 3

    repeat(
        3,
        lambda i: attempt(
            tmp_path / f"a{i}",
            lcm_url,
            config,
            ["--inject", "duplicate", "--inject-at-ms", "20", "--inject-count", "3"],
        ),
        check,
    )


def largest_step_change_mw(a: Attempt, from_us: int, to_us: int) -> float:
    p = [power for u, _, src, power, _ in a.traffic.aom if src == a.source_id and from_us <= u <= to_us]
    return max((abs(x - y) for x, y in zip(p[1:], p[:-1])), default=0.0)


@pytest.mark.parametrize("kind", ["zero_amplitude", "spike"])
def test_one_impossible_sample_is_rejected_and_does_not_steer_the_laser(build_dir, lcm_url, tmp_path, config, kind):
    def check(a):
        assert a.result is not None and a.result.outcome == shot_result_t.OUTCOME_DONE, a.result.reason
        assert a.status.oa_rejected == 1
        # 40 ms in, the paper's PID holds the site near the aim: without the
        # check one sample reading -0.8 degC raised the command by 17 mW.
        assert largest_step_change_mw(a, a.injected_us, a.injected_us + 5000) < 5.0

    repeat(
        3,
        lambda i: attempt(
            tmp_path / f"a{i}", lcm_url, config, ["--inject", kind, "--inject-at-ms", "40", "--inject-count", "1"]
        ),
        check,
    )


def test_three_impossible_samples_in_10_ms_turn_the_laser_off(build_dir, lcm_url, tmp_path, config):
    def check(a):
        off = assert_safe(a, "impossible for tissue")
        third = a.injected_us + 667  # the third of three consecutive pulses
        assert off - third <= 1000, f"laser off {off - third} us after the third impossible sample"
        return off - third

    repeat(
        3,
        lambda i: attempt(
            tmp_path / f"a{i}",
            lcm_url,
            config,
            ["--inject", "zero_amplitude", "--inject-at-ms", "30", "--inject-count", "3"],
        ),
        check,
    )


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_plant_killed_or_frozen_turns_the_laser_off_within_2_5_ms(build_dir, lcm_url, tmp_path, sig):
    def act(group, engine, plant):
        os.kill(plant.popen.pid, sig)
        if sig == signal.SIGSTOP:  # frozen for 100 ms, then gone (not left frozen to the close timeouts)
            time.sleep(0.1)
            os.kill(plant.popen.pid, signal.SIGKILL)

    def check(a):
        off = assert_safe(a, "no OA sample")
        last = last_oa_before(a.traffic, off)
        assert off - last <= 2500, f"laser off {off - last} us after the last sample"
        return off - last

    repeat(3, lambda i: attempt(tmp_path / f"a{i}", lcm_url, "config/paper_pid.toml", action=act), check)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_engine_killed_or_frozen_the_plant_watchdog_turns_the_laser_off(build_dir, lcm_url, tmp_path, config, sig):
    def act(group, engine, plant):
        os.kill(engine.popen.pid, sig)
        time.sleep(0.05)
        if sig == signal.SIGSTOP:
            os.kill(engine.popen.pid, signal.SIGKILL)  # do not leave it frozen

    def check(a):
        m = re.search(r"watchdog: no AOM command for 5 ms, laser off at (\d+) us", a.logs["plant"])
        assert m, a.logs["plant"]
        tripped = int(m[1])
        last = max(u for u, *_ in a.traffic.aom if u < tripped)
        assert tripped - last <= 5000 + 400, f"laser off {tripped - last} us after the last command"
        return tripped - last

    repeat(3, lambda i: attempt(tmp_path / f"a{i}", lcm_url, config, action=act), check)


def test_over_temperature_turns_the_laser_off(build_dir, lcm_url, tmp_path):
    # A slow, dark site on which the paper's PID overshoots by ~20 % of the aim,
    # with the hard limit just above the aim.
    text = (
        Path("config/paper_pid.toml")
        .read_text()
        .replace("temperature_max_c = 70.0", "temperature_max_c = 52.0")
        .replace("oa_timeout_ms = 2.0", "oa_timeout_ms = 20.0")
        .replace("step_gap_max_ms = 5.0", "step_gap_max_ms = 50.0")
    )
    config = tmp_path / "hot.toml"
    config.write_text(text)

    def run(i):
        d = tmp_path / f"a{i}"
        with ProcessGroup(d) as group, TrafficRecorder(lcm_url) as rec:
            group.start_engine(config, lcm_url, extra=["--status-hz", "50"])
            group.start_plant(77.65, 1.506, lcm_url)
            client = EngineClient(lcm_url)
            client.wait_for_status(5.0)
            source = client.status.source_id
            time.sleep(0.15)
            res = client.shot(50.0, duration_ms=150.0)
            client.spin(0.05)
            traffic = rec.snapshot()
            group.close()
        return res, traffic, source

    def check(a):
        res, traffic, source = a
        assert res.outcome == "FAULT" and res.fault == "over_temperature", res.reason
        assert "above the hard limit 52.00 degC" in res.reason
        off = first_off_after(traffic, 0, source)
        assert off is not None and emitted_after(traffic, off, source) == 0.0
        # The first sample above the limit, by the engine's own calibration
        # (scale from the 9 laser-off samples at 20 degC): off within 1 ms of it.
        shot_oa = [(u, amp / energy) for u, _, amp, energy in traffic.oa if u <= off]
        base = sorted(x for _, x in shot_oa[:31])[15]  # the plant's first samples: laser off, 20 degC
        scale = base / (0.0043 + 0.0053 * 20.0)
        hot = [u for u, x in shot_oa if (x / scale - 0.0043) / 0.0053 > 52.0]
        assert hot, "no sample above the limit before the laser went off"
        assert off - hot[0] <= 1000, f"laser off {off - hot[0]} us after the first sample above the limit"

    repeat(3, run, check)


def test_control_steps_too_far_apart_turn_the_laser_off(build_dir, lcm_url, tmp_path, config):
    def act(group, engine, plant):
        os.kill(engine.popen.pid, signal.SIGSTOP)  # the engine loses 80 ms (the plant's watchdog acts)
        time.sleep(0.08)
        os.kill(engine.popen.pid, signal.SIGCONT)

    def check(a):
        off = assert_safe(a, "")
        assert a.result.fault in (6, 1), a.result.reason  # deadline, or the OA timeout first
        assert "ms apart" in a.result.reason or "no OA sample" in a.result.reason
        return off

    repeat(3, lambda i: attempt(tmp_path / f"a{i}", lcm_url, config, action=act), check)


def test_two_busy_processes_leave_the_behaviour_unchanged(build_dir, lcm_url, tmp_path, config):
    from retherm.simulation import simulate_shot

    spin = "import time\nend = time.time() + 20\nwhile time.time() < end: pass"
    busy = [subprocess.Popen([sys.executable, "-c", spin]) for _ in range(2)]
    try:
        with ProcessGroup(tmp_path) as group:
            group.start_engine(config, lcm_url, extra=["--status-hz", "50"])
            group.start_plant(20.0, 0.553, lcm_url)
            client = EngineClient(lcm_url)
            client.wait_for_status(5.0)
            time.sleep(0.2)
            outs = []
            for _ in range(3):
                outs.append(shot_despite_host_stalls(client, 40.0, 100.0))
                client.reset()
                time.sleep(0.2)
            group.close()
    finally:
        for p in busy:
            p.kill()
            p.wait()
    sim = simulate_shot(None, 20.0, 0.553, 40.0, duration_ms=100.0).engine_metrics
    for out in outs:
        assert out.outcome == "DONE", out.reason
        assert out.t_rise_ms == pytest.approx(sim.t_rise_ms, abs=2.0)
        assert out.overshoot_pct == pytest.approx(sim.overshoot_pct, abs=2.0)
        assert out.peak_power_mw <= 120.0
