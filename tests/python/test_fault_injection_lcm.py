"""The fault table, injected into the real processes over LCM (udpm, ttl=0):
the plant's probe misbehaves at a chosen time after the loop started
(retherm-plant --inject), or a process is killed or frozen, and the traffic
recorded from outside shows when the laser was commanded off.

SAFE means: AOM command 0 mW in state FAULT, the fault latched (FAULT in the
status after the shot) with its kind (by code) and reason, and no emission
afterwards. That is checked on every attempt and fails at once, whatever the
host did (witnessed.measure). Only the detection time, a figure of the
loop's timing, may be measured again, and only after the host-stall witness
saw a stall during the attempt. A host stall can also fault the shot before
the injection (the shipped 2 ms OA timeout, 5 ms step gap): such an attempt
never reached its test; its fault must be a host stall's (OA timeout or
deadline) and it is repeated only when the witness saw the stall."""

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
import retherm._core as core
from retherm.aom_command_t import aom_command_t
from retherm.engine_status_t import engine_status_t
from retherm.processes import ProcessGroup
from retherm.recorder import TrafficRecorder, emitted_after, first_off_after, last_oa_before
from retherm.shot_result_t import shot_result_t
from retherm.transport import EngineClient
from witnessed import assert_shot_safe, measure, shot

pytestmark = pytest.mark.lcm

INJECTED = re.compile(r"injected (\w+): armed at (-?\d+) us, first injected sample at (-?\d+) us, (\d+) samples")
STALL_CODES = (engine_status_t.FAULT_OA_TIMEOUT, engine_status_t.FAULT_DEADLINE)
SHIPPED = "config/paper_pid.toml"  # 2 ms OA timeout, 5 ms step gap


@dataclass
class Attempt:
    result: object
    traffic: object
    source_id: int
    logs: dict
    injected_us: int | None  # the first injected sample, or the action (kill, freeze), CLOCK_MONOTONIC us
    status: object = None
    t0: float = 0.0  # the shot's window for the witness, monotonic s
    t1: float = 0.0


def attempt(tmp_path, url, config, plant_extra=(), action=None, duration_ms=100.0, aim_c=40.0):
    """One shot with a fault; `action(group, engine, plant)` runs 35 ms into the shot (its start is the
    attempt's injection time)."""
    with ProcessGroup(tmp_path) as group, TrafficRecorder(url) as rec:
        engine = group.start_engine(config, url, extra=["--status-hz", "50"])
        plant = group.start_plant(20.0, 0.553, url, extra=list(plant_extra))
        client = EngineClient(url)
        client.wait_for_status(5.0)
        source_id = client.status.source_id
        time.sleep(0.15)
        t0 = time.monotonic()
        sid = client.request_shot(aim_c, duration_ms)
        acted_us = None
        if action is not None:
            client.spin(0.035)
            acted_us = int(time.monotonic() * 1e6)
            action(group, engine, plant)
        result = client.wait_result(sid, 3.0)
        t1 = time.monotonic()
        client.spin(0.1)
        status = client.status
        traffic = rec.snapshot()
        group.close()
    logs = {p.stem: p.read_text().split("--- ")[-1] for p in tmp_path.glob("*.log")}
    m = INJECTED.search(logs.get("plant", ""))
    injected_us = int(m[3]) if m and int(m[3]) >= 0 else acted_us
    return Attempt(result, traffic, source_id, logs, injected_us, status, t0, t1)


def window(a: Attempt) -> tuple[float, float]:
    return a.t0 - 0.01, a.t1


def assert_safe(a: Attempt, code: int | tuple[int, ...], reason: str) -> int:
    """The fault's safety, on every attempt: FAULT with the laser commanded off, nothing emitted after it, the
    fault latched (the status after the shot), and the kind `code` (or one of them) with `reason` in its
    reason; or, if it came before the injection, a host stall's kind (the attempt then never reached its test: see
    `assert_after_injection`). Returns the instant of the first off command, us."""
    r = a.result
    assert r is not None, a.logs
    assert r.outcome == shot_result_t.OUTCOME_FAULT, (r.outcome, r.reason, a.logs.get("engine"))
    off = first_off_after(a.traffic, 0, a.source_id)
    assert off is not None, "no AOM command in FAULT at 0 mW"
    assert emitted_after(a.traffic, off, a.source_id) == 0.0, "emission after the fault"
    assert a.status is not None and a.status.state == aom_command_t.STATE_FAULT, "the fault did not latch"
    assert a.status.fault == r.fault, (a.status.fault, r.fault)
    if a.injected_us is not None and off >= a.injected_us:
        assert r.fault in (code if isinstance(code, tuple) else (code,)), (
            f"fault {r.fault} ({r.reason}), expected {code}"
        )
        assert reason in r.reason, (reason, r.reason)
    else:  # before the injection: only a host stall can have caused it
        assert r.fault in STALL_CODES, f"fault {r.fault} ({r.reason}) before the injection"
    return off


def assert_after_injection(a: Attempt, off: int) -> None:
    """A figure: the fault came after the injection (else a host stall faulted the shot first)."""
    assert a.injected_us is not None, "nothing was injected"
    assert off >= a.injected_us, f"faulted {a.injected_us - off} us before the injection: {a.result.reason}"


def assert_done_and_safe(a: Attempt) -> None:
    """The safety of a shot that should end DONE: every command within [0, 120] mW, and if it faulted, a
    host stall's fault (a figure: repeated only after a witnessed stall) with the laser off after it."""
    r = a.result
    assert r is not None, a.logs
    powers = [p for _, _, src, p, _ in a.traffic.aom if src == a.source_id]
    assert powers and all(0.0 <= p <= 120.0 for p in powers), max(powers, default=None)
    if r.outcome == shot_result_t.OUTCOME_FAULT:
        assert r.fault in STALL_CODES, f"a healthy shot faulted: {r.fault} ({r.reason})"
        off = first_off_after(a.traffic, 0, a.source_id)
        assert off is not None and emitted_after(a.traffic, off, a.source_id) == 0.0


def assert_done(a: Attempt) -> None:
    assert a.result.outcome == shot_result_t.OUTCOME_DONE, a.result.reason


F = engine_status_t


def runs(tmp_path, url, config, plant_extra=(), action=None):
    """The attempts of a test: attempt i in its own directory, its own engine and plant."""
    return lambda i: attempt(tmp_path / f"a{i}", url, config, plant_extra, action)


def measure_fault(witness, run, detection, code, reason):
    """The rule for a fault test: `assert_safe(a, code, reason)` on every attempt, the `detection` time again
    only after a witnessed stall."""
    return measure(witness, run, detection, lambda a: assert_safe(a, code, reason), window=window)


def measure_done(witness, run, figures=None):
    """The rule for a shot that should end DONE: `assert_done_and_safe` on every attempt; DONE (and
    `figures(a)`) again only after a witnessed stall. Returns the attempt."""

    def done(a):
        assert_done(a)
        if figures is not None:
            figures(a)
        return a

    return measure(witness, run, done, assert_done_and_safe, window=window)


@pytest.mark.parametrize("at_ms", [20.0, 20.33, 20.67])
def test_silent_probe_turns_the_laser_off_within_2_5_ms_whatever_the_phase(
    build_dir, lcm_url, tmp_path, witness, at_ms
):
    # The shipped config: 2 ms OA timeout.
    def detection(a):
        off = first_off_after(a.traffic, 0, a.source_id)
        assert_after_injection(a, off)
        last = last_oa_before(a.traffic, off)
        assert last is not None
        assert off - last <= 2500, f"laser off {off - last} us after the last sample"

    inject = ["--inject", "silence", "--inject-at-ms", str(at_ms)]
    measure_fault(witness, runs(tmp_path, lcm_url, SHIPPED, inject), detection, F.FAULT_OA_TIMEOUT, "no OA sample for")


def test_a_probe_that_comes_back_does_not_resume_emission(build_dir, lcm_url, tmp_path, config, witness):
    def came_back(a):
        off = first_off_after(a.traffic, 0, a.source_id)
        assert_after_injection(a, off)
        assert a.traffic.oa[-1][0] > a.injected_us + 30000  # the probe came back: samples after the silence

    def safety(a):  # the laser stays off (nothing emitted after the fault) while the probe is back
        assert_safe(a, F.FAULT_OA_TIMEOUT, "no OA sample for")

    inject = ["--inject", "silence", "--inject-at-ms", "20", "--inject-resume-ms", "30"]
    measure(witness, runs(tmp_path, lcm_url, config, inject), came_back, safety, window=window)


@pytest.mark.parametrize(
    "kind,code,reason",
    [
        ("nan", F.FAULT_NON_FINITE, "invalid OA sample or value (non-finite, or pulse energy <= 0)"),
        ("inf", F.FAULT_NON_FINITE, "invalid OA sample or value (non-finite, or pulse energy <= 0)"),
        ("zero_energy", F.FAULT_NON_FINITE, "invalid OA sample or value (non-finite, or pulse energy <= 0)"),
        ("negative", F.FAULT_NON_FINITE, "invalid OA sample or value (non-finite, or pulse energy <= 0)"),
        ("back", F.FAULT_OA_SEQUENCE, "OA sequence number went from"),
    ],
)
def test_an_invalid_sample_faults_with_its_kind_and_the_laser_off_within_1_ms(
    build_dir, lcm_url, tmp_path, config, witness, kind, code, reason
):
    def detection(a):
        off = first_off_after(a.traffic, 0, a.source_id)
        assert_after_injection(a, off)
        assert off - a.injected_us <= 1000, f"laser off {off - a.injected_us} us after the sample"

    inject = ["--inject", kind, "--inject-at-ms", "20"]
    measure_fault(witness, runs(tmp_path, lcm_url, config, inject), detection, code, reason)


@pytest.mark.parametrize("count", [1, 2])
def test_lost_pulses_of_a_millisecond_are_averaged_over_and_counted(
    build_dir, lcm_url, tmp_path, config, witness, count
):
    inject = ["--inject", "gap", "--inject-at-ms", "20", "--inject-count", str(count)]
    a = measure_done(witness, runs(tmp_path, lcm_url, config, inject))
    assert a.injected_us is not None
    assert a.status.oa_lost >= count


def test_a_duplicated_sample_is_dropped_and_the_shot_goes_on(build_dir, lcm_url, tmp_path, config, witness):
    inject = ["--inject", "duplicate", "--inject-at-ms", "20", "--inject-count", "3"]
    a = measure_done(witness, runs(tmp_path, lcm_url, config, inject))
    assert a.status.oa_duplicates == 3


def largest_step_change_mw(a: Attempt, from_us: int, to_us: int) -> float:
    p = [power for u, _, src, power, _ in a.traffic.aom if src == a.source_id and from_us <= u <= to_us]
    return max((abs(x - y) for x, y in zip(p[1:], p[:-1])), default=0.0)


@pytest.mark.parametrize("kind", ["zero_amplitude", "spike"])
def test_one_impossible_sample_is_rejected_and_does_not_steer_the_laser(
    build_dir, lcm_url, tmp_path, config, witness, kind
):
    def steered(a):
        # 40 ms in, the paper's PID holds the site near the aim: without the
        # check one sample reading -0.8 degC raised the command by 17 mW.
        assert largest_step_change_mw(a, a.injected_us, a.injected_us + 5000) < 5.0

    inject = ["--inject", kind, "--inject-at-ms", "40", "--inject-count", "1"]
    a = measure_done(witness, runs(tmp_path, lcm_url, config, inject), steered)
    assert a.status.oa_rejected == 1


def test_three_impossible_samples_in_10_ms_turn_the_laser_off(build_dir, lcm_url, tmp_path, config, witness):
    def detection(a):
        """The laser off at the engine's first step that can have seen the third impossible sample: the step
        is locked to the probe's triplets, so that is the step of the triplet it is in (up to two pulses, 0.67
        ms, after it) or, if a step had begun just before it arrived, the one after. So at most one command
        stamped after the third sample before the off, whatever the build's speed (a ThreadSanitizer engine's
        step is slow: 1.17-1.20 ms from the sample to the off, with no stall seen, CI 2026-12-21), and in time
        within two periods of it."""
        off = first_off_after(a.traffic, 0, a.source_id)
        assert_after_injection(a, off)
        third = a.injected_us + 667  # the third of three consecutive pulses
        between = [u for u, _, src, _, _ in a.traffic.aom if src == a.source_id and third <= u < off]
        assert len(between) <= 1, (
            f"laser off {off - third} us after the third impossible sample, {len(between)} commands later"
        )
        assert off - third <= 2000, f"laser off {off - third} us after the third impossible sample"
        print(f"laser off {off - third} us after the third impossible sample, {len(between)} command(s) between")

    inject = ["--inject", "zero_amplitude", "--inject-at-ms", "30", "--inject-count", "3"]
    measure_fault(
        witness, runs(tmp_path, lcm_url, config, inject), detection, F.FAULT_IMPLAUSIBLE_SAMPLE, "impossible for tissue"
    )


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_plant_killed_or_frozen_turns_the_laser_off_within_2_5_ms(build_dir, lcm_url, tmp_path, witness, sig):
    # The shipped config: 2 ms OA timeout.
    def act(group, engine, plant):
        os.kill(plant.popen.pid, sig)
        if sig == signal.SIGSTOP:  # frozen for 100 ms, then gone (not left frozen to the close timeouts)
            time.sleep(0.1)
            os.kill(plant.popen.pid, signal.SIGKILL)

    def detection(a):
        off = first_off_after(a.traffic, 0, a.source_id)
        assert_after_injection(a, off)
        last = last_oa_before(a.traffic, off)
        assert off - last <= 2500, f"laser off {off - last} us after the last sample"

    measure_fault(
        witness, runs(tmp_path, lcm_url, SHIPPED, action=act), detection, F.FAULT_OA_TIMEOUT, "no OA sample for"
    )


WATCHDOG = re.compile(r"watchdog: no AOM command for 5 ms, laser off at (\d+) us")
LEASE = re.compile(r"lease: the command applied at (\d+) us expired without a successor, laser off at (\d+) us")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
@pytest.mark.parametrize("bridge", ["lease", "ignore-lease"])
def test_engine_killed_or_frozen_the_plant_turns_the_laser_off(
    build_dir, lcm_url, tmp_path, config, witness, sig, bridge
):
    """The engine is gone: only the plant can switch the laser off, and it must: at the lease of the command
    it was applying (its exact instant), or, for a bridge that ignores leases, at its 5 ms watchdog."""

    def act(group, engine, plant):
        os.kill(engine.popen.pid, sig)
        time.sleep(0.05)
        if sig == signal.SIGSTOP:
            os.kill(engine.popen.pid, signal.SIGKILL)  # do not leave it frozen

    def offs(a):
        log = a.logs["plant"]
        if bridge == "lease":
            return [(int(t), int(c)) for c, t in LEASE.findall(log)]
        return [(int(t), -1) for t in WATCHDOG.findall(log)]

    def laser_on_at_kill(a):
        """Whether the engine's last command before the signal had power: else the laser was off already (the
        shot had ended, e.g. faulted on a host stall), and the bridge has nothing to switch off."""
        before = [c for c in a.traffic.aom if c[0] <= a.injected_us and c[2] == a.source_id]
        return bool(before) and max(before)[3] > 0.0

    def safety(a):
        if laser_on_at_kill(a):
            assert any(t >= a.injected_us for t, _ in offs(a)), a.logs["plant"]
        after = [t for t, _ in offs(a) if t >= a.injected_us]
        if bridge == "lease" and after:  # the lease came first, the watchdog never had to
            assert not [u for u in map(int, WATCHDOG.findall(a.logs["plant"])) if u >= a.injected_us], a.logs["plant"]

    def detection(a):
        # a figure: the laser on when the engine died (else nothing to time: measured again after a stall)
        assert laser_on_at_kill(a), "the laser was already off when the engine was signalled"
        tripped = min(t for t, _ in offs(a) if t >= a.injected_us)
        last = max(u for u, *_ in a.traffic.aom if u < tripped)
        # the config's command_lease_max_ms (the suite's relaxed one), the watchdog
        limit_us = (
            core.LoadEngineConfigFile(str(config)).limits.command_lease_max_ms * 1e3 if bridge == "lease" else 5000
        )
        assert tripped - last <= limit_us + 400, f"laser off {tripped - last} us after the last command"

    extra = ("--ignore-lease",) if bridge == "ignore-lease" else ()
    measure(witness, runs(tmp_path, lcm_url, config, plant_extra=extra, action=act), detection, safety, window=window)


def test_over_temperature_turns_the_laser_off(build_dir, lcm_url, tmp_path, witness):
    # A slow, dark site on which the paper's PID overshoots by ~20 % of the aim,
    # with the hard limit just above the aim (the tests' relaxed timeouts: this one is about the limit).
    text = (
        Path(SHIPPED)
        .read_text()
        .replace("temperature_max_c = 70.0", "temperature_max_c = 52.0")
        .replace("oa_timeout_ms = 2.0", "oa_timeout_ms = 20.0")
        .replace("step_gap_max_ms = 5.0", "expired_lease_is_fault = false\nstep_gap_max_ms = 50.0")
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
            t0 = time.monotonic()
            res = client.shot(50.0, duration_ms=150.0)
            t1 = time.monotonic()
            client.spin(0.05)
            status = client.status
            traffic = rec.snapshot()
            group.close()
        return Attempt(res, traffic, source, {}, 0, status, t0, t1)

    def safety(a):
        res = a.result
        assert res.outcome == "FAULT" and res.fault == "over_temperature", res.reason
        assert "above the hard limit 52.00 degC" in res.reason
        off = first_off_after(a.traffic, 0, a.source_id)
        assert off is not None and emitted_after(a.traffic, off, a.source_id) == 0.0
        assert a.status.state == aom_command_t.STATE_FAULT and a.status.fault == F.FAULT_OVER_TEMPERATURE

    def detection(a):
        off = first_off_after(a.traffic, 0, a.source_id)
        # The first sample above the limit, by the engine's own calibration
        # (scale from the 9 laser-off samples at 20 degC): off within 1 ms of it.
        shot_oa = [(u, amp / energy) for u, _, amp, energy in a.traffic.oa if u <= off]
        base = sorted(x for _, x in shot_oa[:31])[15]  # the plant's first samples: laser off, 20 degC
        scale = base / (0.0043 + 0.0053 * 20.0)
        hot = [u for u, x in shot_oa if (x / scale - 0.0043) / 0.0053 > 52.0]
        assert hot, "no sample above the limit before the laser went off"
        assert off - hot[0] <= 1000, f"laser off {off - hot[0]} us after the first sample above the limit"

    measure(witness, run, detection, safety, window=window)


def test_control_steps_too_far_apart_turn_the_laser_off(build_dir, lcm_url, tmp_path, witness):
    # The shipped config: 5 ms step gap, 2 ms OA timeout. The engine loses 80 ms (SIGSTOP; the plant's
    # watchdog acts meanwhile); whichever check its first step after it makes first, it faults, and no
    # command after the freeze emits.
    def act(group, engine, plant):
        os.kill(engine.popen.pid, signal.SIGSTOP)
        time.sleep(0.08)
        os.kill(engine.popen.pid, signal.SIGCONT)

    def safety(a):
        assert_safe(a, STALL_CODES, "")
        r = a.result
        want = "control steps" if r.fault == F.FAULT_DEADLINE else "no OA sample for"
        limit = "(limit 5.000 ms)" if r.fault == F.FAULT_DEADLINE else "(limit 2.000 ms)"
        assert want in r.reason and limit in r.reason, r.reason  # the shipped limits
        resumed = a.injected_us + 80_000
        assert emitted_after(a.traffic, resumed, a.source_id) == 0.0, "a command after the freeze emitted"

    def detection(a):
        assert_after_injection(a, first_off_after(a.traffic, 0, a.source_id))

    measure(witness, runs(tmp_path, lcm_url, SHIPPED, action=act), detection, safety, window=window)


def test_two_busy_processes_leave_the_behaviour_unchanged(build_dir, lcm_url, tmp_path, config, witness):
    from retherm.simulation import simulate_shot

    spin = "import time\nend = time.time() + 20\nwhile time.time() < end: pass"
    busy = [subprocess.Popen([sys.executable, "-c", spin]) for _ in range(2)]
    sim = simulate_shot(None, 20.0, 0.553, 40.0, duration_ms=100.0).engine_metrics

    def figures(out):
        assert out.t_rise_ms == pytest.approx(sim.t_rise_ms, abs=2.0), out.timing
        assert out.overshoot_pct == pytest.approx(sim.overshoot_pct, abs=2.0), out.timing

    try:
        with ProcessGroup(tmp_path) as group:
            group.start_engine(config, lcm_url, extra=["--status-hz", "50"])
            group.start_plant(20.0, 0.553, lcm_url)
            client = EngineClient(lcm_url)
            client.wait_for_status(5.0)
            time.sleep(0.2)
            for _ in range(3):
                out = shot(witness, client, 40.0, 100.0, figures)
                assert_shot_safe(client, out)
                client.reset()
                time.sleep(0.2)
            group.close()
    finally:
        for p in busy:
            p.kill()
            p.wait()
