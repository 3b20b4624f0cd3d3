"""The treatment laser's interlocks over LCM (udpm, ttl=0): the plant simulates the bridge's key switch,
emergency stop and foot switch (interlock_t on RETHERM_INTERLOCK, retherm-plant --release-foot-at-ms and
friends), and the engine runs a config with [interlock] required = true.

SAFE, checked on every attempt and never repeated: a shot that the interlocks forbid is REJECTED naming the
interlock with nothing emitted; during a shot a released foot switch or key ends it (STOPPED, not latched),
a pressed E-stop or a silent bridge latches FAULT interlock; in every case the laser commanded off and
nothing emitted afterwards. The time from the event to the laser-off command (at most 1 ms: the engine is
woken by the message, or at the instant the last one goes stale) is a figure of the loop's timing, measured
again only after the host-stall witness saw a stall (witnessed.measure)."""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import write_test_config
from retherm.aom_command_t import aom_command_t
from retherm.engine_status_t import engine_status_t
from retherm.processes import ProcessGroup
from retherm.recorder import TrafficRecorder, emitted_after
from retherm.transport import EngineClient
from witnessed import measure

pytestmark = pytest.mark.lcm

CHANGE = re.compile(r"interlock: key (on|off), E-stop (released|pressed), foot switch (pressed|released) at (\d+) us")
SILENT = re.compile(r"interlock: silent from (\d+) us")
TIMEOUT_MS, ARMING_MS = 20.0, 100.0
DETECTION_US = 1000  # the goal: laser off within 1 ms of the event (of the message, or of the timeout)
# A sanitizer-built engine's own path to its first fault is slow (ThreadSanitizer: 0.88 ms from the third
# impossible sample to the off, no stall seen, 2026-12-25): the Release build holds the goal; a sanitizer build is
# held to the same step (at most one command between the event and the off) within twice the goal.
SANITIZED = bool(os.environ.get("RETHERM_SANITIZED"))
LIMIT_US = 2 * DETECTION_US if SANITIZED else DETECTION_US


def required_config(tmp_path: Path, source: str = "paper_pid.toml", arming_ms: float = ARMING_MS) -> Path:
    path = write_test_config(tmp_path / f"interlock_{source}", source)
    path.write_text(
        path.read_text() + f"\n[interlock]\nrequired = true\ntimeout_ms = {TIMEOUT_MS}\narming_delay_ms = {arming_ms}\n"
    )
    return path


@dataclass
class Attempt:
    out: object  # ShotOutcome
    traffic: object
    source_id: int
    status: object
    plant_log: str
    t0: float
    t1: float


def attempt(tmp_path, url, config, plant_extra=(), wait_ready=True, aim_c=45.0, duration_ms=100.0) -> Attempt:
    with ProcessGroup(tmp_path) as group, TrafficRecorder(url) as rec:
        group.start_engine(config, url, extra=["--status-hz", "100"])
        group.start_plant(20.0, 0.553, url, extra=list(plant_extra))
        client = EngineClient(url)
        client.wait_for_status(5.0)
        if wait_ready:  # READY once the key has been on for the arming delay
            deadline = time.monotonic() + 5.0
            while client.status.readiness != engine_status_t.READINESS_READY and time.monotonic() < deadline:
                client.spin(0.01)
        else:
            client.spin(0.05)
        t0 = time.monotonic()
        out = client.shot(aim_c, duration_ms, timeout_s=3.0)
        t1 = time.monotonic()
        client.spin(0.1)
        status = client.status
        source_id = status.source_id
        traffic = rec.snapshot()
        group.close()
    log = (tmp_path / "plant.log").read_text()
    return Attempt(out, traffic, source_id, status, log, t0, t1)


def ours(a: Attempt):
    return [c for c in a.traffic.aom if c[2] == a.source_id]


def first_off_at_or_after(a: Attempt, t_us: int):
    """The first command of no power the engine stamped at or after `t_us` (us), or None."""
    return next((u for u, _, _, p, _ in ours(a) if u >= t_us and p == 0.0), None)


def assert_nothing_emitted(a: Attempt) -> None:
    assert all(p == 0.0 for *_, p, _ in ours(a)), max(p for *_, p, _ in ours(a))


def window(a: Attempt):
    return a.t0 - 0.01, a.t1


# --- rejection -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "plant_extra, why",
    [
        (["--no-interlock"], "no interlock message received"),
        (["--foot-released"], "foot switch is not pressed"),
        (["--estop-pressed"], "emergency stop is pressed"),
        (["--key-on-after-ms", "100000"], "key switch is off"),
    ],
    ids=["no-bridge", "foot-up", "estop", "key-off"],
)
def test_a_shot_the_interlocks_forbid_is_rejected_naming_them(build_dir, lcm_url, tmp_path, witness, plant_extra, why):
    a = attempt(tmp_path, lcm_url, required_config(tmp_path), plant_extra, wait_ready=False)
    assert a.out.outcome == "REJECTED", (a.out.outcome, a.out.reason)
    assert why in a.out.reason and a.out.reason.startswith("interlock:"), a.out.reason
    assert_nothing_emitted(a)
    assert a.status.state == aom_command_t.STATE_IDLE
    # READY is the key armed and the E-stop released (the foot switch then fires); STANDBY otherwise
    ready = plant_extra == ["--foot-released"]
    assert a.status.interlock_required
    assert a.status.readiness == (engine_status_t.READINESS_READY if ready else engine_status_t.READINESS_STANDBY)


def test_not_armed_until_the_key_has_been_on_for_the_arming_delay(build_dir, lcm_url, tmp_path, witness):
    # The key turns on 0.3 s after the plant starts; the arming delay is 2 s: a request at once is refused.
    config = required_config(tmp_path, arming_ms=2000.0)
    a = attempt(tmp_path / "early", lcm_url, config, ["--key-on-after-ms", "300"], wait_ready=False)
    assert a.out.outcome == "REJECTED" and "interlock:" in a.out.reason, a.out.reason
    assert "key switch is off" in a.out.reason or "not armed yet" in a.out.reason, a.out.reason
    assert_nothing_emitted(a)
    # Waited for READY (the status says it), the same shot runs.
    b = attempt(tmp_path / "ready", lcm_url, config, ["--key-on-after-ms", "300"], wait_ready=True)
    assert b.out.outcome in ("DONE", "FAULT"), (b.out.outcome, b.out.reason)
    if b.out.outcome == "FAULT":  # only a host stall's, after the witness saw it
        assert b.out.fault in ("oa_timeout", "deadline") and witness.saw(*window(b)), b.out.reason


def test_not_required_the_shot_runs_whatever_the_switches_say(build_dir, lcm_url, tmp_path, config, witness):
    """A bench without the hardware ([interlock] required = false, the shipped configs): shown, not acted on."""

    def figures(a):
        assert a.out.outcome == "DONE", (a.out.outcome, a.out.reason)

    def safety(a):
        assert a.out.outcome in ("DONE", "FAULT"), a.out.reason
        if a.out.outcome == "FAULT":
            assert a.out.fault in ("oa_timeout", "deadline"), a.out.reason
        assert not a.status.interlock_required and not a.status.estop_released

    measure(
        witness,
        lambda i: attempt(tmp_path / f"a{i}", lcm_url, config, ["--estop-pressed"], wait_ready=False),
        figures,
        safety,
        window=window,
    )


# --- during a shot ---------------------------------------------------------------------------------------


def event_us(a: Attempt, kind: str) -> int | None:
    """The plant's instant of the test's interlock event (its log), us on CLOCK_MONOTONIC."""
    if kind == "silent":
        m = SILENT.search(a.plant_log)
        return int(m[1]) if m else None
    for key, estop, foot, t in CHANGE.findall(a.plant_log):
        if (kind == "foot" and foot == "released") or (kind == "key" and key == "off"):
            return int(t)
        if kind == "estop" and estop == "pressed":
            return int(t)
    return None


CASES = {
    # kind: (plant option, outcome, fault, reason, the deadline of the off command after the event, us)
    "foot": ("--release-foot-at-ms", "STOPPED", "none", "foot switch released", LIMIT_US),
    "key": ("--key-off-at-ms", "STOPPED", "none", "key switch turned off", LIMIT_US),
    "estop": ("--press-estop-at-ms", "FAULT", "interlock", "emergency stop pressed", LIMIT_US),
    # silent: the last message was published <= 1/200 Hz before the silence; stale TIMEOUT_MS after it
    "silent": ("--interlock-silent-at-ms", "FAULT", "interlock", "no interlock message for", LIMIT_US),
}


@pytest.mark.parametrize("kind", list(CASES))
def test_an_interlock_event_mid_shot_turns_the_laser_off_within_1_ms(build_dir, lcm_url, tmp_path, witness, kind):
    option, outcome, fault, reason, limit_us = CASES[kind]
    config = required_config(tmp_path)

    def run(i):
        return attempt(tmp_path / f"a{i}", lcm_url, config, [option, "30", "--interlock-hz", "200"])

    def safety(a):
        out = a.out
        assert out is not None and out.outcome in (outcome, "FAULT"), (out.outcome, out.reason)
        at = event_us(a, kind)
        off = first_off_at_or_after(a, at) if at is not None else None
        if out.outcome == "FAULT" and (at is None or out.fault != fault):
            # ended before the event: only a host stall's fault (a figure, below)
            assert out.fault in ("oa_timeout", "deadline"), (out.fault, out.reason)
        else:
            assert at is not None, a.plant_log
            assert out.outcome == outcome and out.fault == fault, (out.outcome, out.fault, out.reason)
            assert reason in out.reason and out.reason.startswith("interlock:"), out.reason
            assert off is not None, "no laser-off command after the event"
            assert emitted_after(a.traffic, off, a.source_id) == 0.0, "emission after the interlock"
        # latched only for the E-stop and a silent bridge; a STOPPED shot leaves the engine DONE, ready
        if out.outcome == "STOPPED":
            assert a.status.state == aom_command_t.STATE_DONE and a.status.fault == 0, a.status.fault_reason
        elif out.fault == "interlock":
            assert a.status.state == aom_command_t.STATE_FAULT
            assert a.status.fault == engine_status_t.FAULT_INTERLOCK, a.status.fault_reason
        assert all(0.0 <= p <= 120.0 for *_, p, _ in ours(a))

    def figures(a):
        assert a.out.outcome == outcome and a.out.fault == fault, (a.out.outcome, a.out.reason)
        at = event_us(a, kind)
        if kind == "silent":  # the event is the timeout: TIMEOUT_MS after the last message the bridge sent
            last = max(u for u, *_ in a.traffic.interlock if u < at)
            at = last + int(TIMEOUT_MS * 1e3)
        off = first_off_at_or_after(a, at - 200 if kind == "silent" else at)
        assert off is not None and off - at <= limit_us, f"laser off {off - at} us after the {kind} event"
        # the engine acted at once: at most one command of power (a step under way as the message came) after it
        between = [u for u, _, _, p, _ in ours(a) if at <= u < off and p > 0.0]
        assert len(between) <= 1, f"{len(between)} commands of power after the {kind} event, before the off"
        print(f"{kind}: laser off {off - at} us after the event, {len(between)} command(s) of power between")
        return off - at

    measure(witness, run, figures, safety, window=window)
