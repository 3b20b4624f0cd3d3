"""The two rows of the fault table that disturb the host rather than the
messages, injected into the real engine and plant over LCM (udpm, ttl=0):

- CPU load: two busy processes, one per core of this 2-core machine, while
  the engine treats shots. The engine and the plant run SCHED_FIFO, so the
  shots must come out as without the load; only timing statistics may move.
- A wall-clock jump of +-1 h in the middle of a shot, made on the real system
  clock (clock_settime, as root) and undone right after the shot from
  CLOCK_MONOTONIC. The engine and the plant read only CLOCK_MONOTONIC, so
  nothing may happen: the shot ends DONE with the same metrics as a shot
  without the jump.

Both compare against reference shots of the same processes on the same site,
noise-free. A host stall of this VM can still disturb one shot: a comparison
is made again (a reference shot and a disturbed one) only after the
host-stall witness saw a stall during the attempt (witnessed.measure), never
with a looser tolerance; the power limit is checked on every shot."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from retherm import _core
from retherm.processes import ProcessGroup
from retherm.transport import EngineClient, ShotOutcome
from witnessed import assert_shot_safe, measure, shot

pytestmark = pytest.mark.lcm

TAU_MS, KAPPA, AIM_C, DURATION_MS = 20.0, 0.553, 40.0, 200.0
# Two noise-free shots of the same site over LCM differ by 0.02-0.05 ms in
# rise (docs/performance.md); a shot a host stall hit, by up to 0.75 ms.
RISE_TOL_MS, M_TOL_PCT, RATIO_TOL_PCT = 0.5, 0.5, 0.3
# An engine built with a sanitizer (make sanitize) is judged on what it does
# (DONE, every step, no fault, the limit), not on its timing: its slower steps
# spread the shots' metrics beyond those tolerances on a loaded host.
SANITIZED = bool(os.environ.get("RETHERM_SANITIZED"))


def start(group, url, config):
    group.start_engine(config, url, extra=["--status-hz", "50"])
    group.start_plant(TAU_MS, KAPPA, url)
    client = EngineClient(url)
    client.wait_for_status(5.0)
    time.sleep(0.1)
    return client


# Between two shots the site cools back to the start temperature that the
# calibration assumes: 8 tau (a shot on a warm site starts from another scale).
COOL_S = 8 * TAU_MS * 1e-3


def reference_shot(witness, client):
    time.sleep(COOL_S)
    return shot(witness, client, AIM_C, DURATION_MS)


def differences(out, ref):
    """What differs between a shot and the reference shot, beyond the tolerances ('' if nothing)."""
    print(
        f"shot {out.shot_id}: {out.outcome}, t_rise {out.t_rise_ms:.3f} ms (reference {ref.t_rise_ms:.3f}), "
        f"M {out.overshoot_pct:.3f} % ({ref.overshoot_pct:.3f}), "
        f"T_ratio {out.t_ratio_pct:.3f} % ({ref.t_ratio_pct:.3f}), timing {out.timing}"
    )
    found = []
    if out.outcome != "DONE":
        found.append(f"outcome {out.outcome} ({out.reason})")
    metrics = (("t_rise_ms", RISE_TOL_MS), ("overshoot_pct", M_TOL_PCT), ("t_ratio_pct", RATIO_TOL_PCT))
    for name, tol in metrics if not SANITIZED else ():
        a, b = getattr(out, name), getattr(ref, name)
        if not abs(a - b) <= tol:
            found.append(f"{name} {a:.3f} against {b:.3f} without the disturbance")
    # The calibration takes 3-5 steps, as its 9 samples arrive; what must not change is the shot.
    controlled, controlled_ref = controlled_steps(out), controlled_steps(ref)
    if controlled != controlled_ref or controlled != round(DURATION_MS):
        found.append(f"{controlled} controlled steps against {controlled_ref} (planned {DURATION_MS:.0f})")
    return "; ".join(found)


def compare(witness, client, run, figures, window):
    """The rule for a disturbed shot against its reference: both safe on every attempt, the comparison again
    (after a RESET) only after a stall the witness saw in the attempt's `window(a)`."""

    def between(_a):
        client.reset()
        time.sleep(0.2)

    def safety(a):
        assert_shot_safe(client, a[0], healthy=True)
        assert_shot_safe(client, a[1], healthy=True)

    measure(witness, run, figures, safety, window=window, between=between)


def controlled_steps(out) -> int:
    """The shot's steps in CONTROLLING (the 1 ms steps of the planned duration)."""
    return int(np.count_nonzero(out.trace["state"] == int(_core.EngineState.kControlling)))


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_two_busy_processes_change_nothing_but_timing(build_dir, lcm_url, tmp_path, config, witness):
    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config)
        shares = []

        def run(_i):  # a reference shot without the load, then one with it
            t0 = time.monotonic()
            ref = reference_shot(witness, client)
            busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
            try:
                time.sleep(max(0.3, COOL_S))  # the site cools; the scheduler spreads them over both cores
                t1, cpu0 = time.monotonic(), sum(cpu_seconds(p.pid) for p in busy)
                out = client.shot(AIM_C, duration_ms=DURATION_MS)
                shares.append((sum(cpu_seconds(p.pid) for p in busy) - cpu0) / (time.monotonic() - t1))
            finally:
                for p in busy:
                    p.kill()
                    p.wait()
            return ref, out, (t0, time.monotonic())

        def figures(a):
            ref, out, _ = a
            problem = differences(out, ref)
            assert not problem, f"under load: {problem}"

        compare(witness, client, run, figures, window=lambda a: a[2])
        client.spin(0.05)
        codes = group.close()
    assert codes == {"plant": 0, "engine": 0}, [p.read_text() for p in tmp_path.glob("*.log")]
    # The load was real: the busy processes ran during the shot (they get up to both cores on an
    # otherwise idle host, 0.35-0.75 of one beside a build on this VM).
    print(f"the busy processes used {shares} CPUs during the loaded shots")
    assert shares[-1] > 0.2, f"the busy processes used only {shares[-1]:.2f} CPUs"


class WallClock:
    """Moves CLOCK_REALTIME by an offset and puts it back from CLOCK_MONOTONIC,
    so that the system clock is off only while the jump lasts."""

    def __init__(self):
        self._offset = None

    def jump(self, seconds: float) -> None:
        self._offset = time.clock_gettime(time.CLOCK_REALTIME) - time.clock_gettime(time.CLOCK_MONOTONIC)
        time.clock_settime(time.CLOCK_REALTIME, time.clock_gettime(time.CLOCK_MONOTONIC) + self._offset + seconds)

    def restore(self) -> None:
        if self._offset is not None:
            time.clock_settime(time.CLOCK_REALTIME, time.clock_gettime(time.CLOCK_MONOTONIC) + self._offset)
            self._offset = None


def can_set_the_clock() -> bool:
    try:
        now = time.clock_gettime(time.CLOCK_REALTIME)
        time.clock_settime(time.CLOCK_REALTIME, now)
        return True
    except PermissionError:
        return False


@pytest.mark.skipif(not can_set_the_clock(), reason="setting the system clock needs root (CAP_SYS_TIME)")
@pytest.mark.parametrize("jump_s", [3600.0, -3600.0], ids=["plus_1h", "minus_1h"])
def test_wall_clock_jump_during_a_shot_changes_nothing(build_dir, lcm_url, tmp_path, config, witness, jump_s):
    clock, offset_before = WallClock(), clock_offset_now()
    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config)
        wall = []

        def run(attempt):  # a reference shot, then one with the jump
            t0 = time.monotonic()
            ref = reference_shot(witness, client)
            sid = 9000 + attempt  # explicit: the client's default shot id is taken from the wall clock
            statuses_before = client.status.utime
            time.sleep(COOL_S)
            client.request_shot(AIM_C, DURATION_MS, shot_id=sid)
            try:
                client.spin(0.02)  # calibration (3 ms) and the start of the rise (t_rise ~31 ms)
                before = time.time()
                clock.jump(jump_s)
                wall.append(time.time() - before)
                client.spin(0.25)  # the rest of the shot and its result, with the clock off by jump_s
            finally:
                clock.restore()
            m = client.wait_result(sid, 3.0)
            assert m is not None, f"no result of shot {sid} after a {jump_s:+.0f} s clock jump"
            out = ShotOutcome.from_message(m)
            client.spin(0.1)
            return ref, out, client.status.utime > statuses_before, (t0, time.monotonic())

        def figures(a):
            ref, out, status_after, _ = a
            problem = differences(out, ref) + ("" if status_after else "; no status after the jump")
            assert not problem, f"after a {jump_s:+.0f} s wall-clock jump: {problem}"

        compare(witness, client, run, figures, window=lambda a: a[3])
        codes = group.close()
    assert all(abs(w - jump_s) < 1.0 for w in wall), f"the clock did not jump: {wall}"
    assert abs(clock_offset_now() - offset_before) < 0.05, "the system clock was not put back"
    assert codes == {"plant": 0, "engine": 0}, [p.read_text() for p in tmp_path.glob("*.log")]


def clock_offset_now() -> float:
    """CLOCK_REALTIME - CLOCK_MONOTONIC, s: constant while nobody sets the clock."""
    return time.clock_gettime(time.CLOCK_REALTIME) - time.clock_gettime(time.CLOCK_MONOTONIC)
