"""retherm.monitor and tools/monitor.py without processes: messages published
on an in-process LCM (memq) or on a silent test URL."""

from __future__ import annotations

import io
import math
import re
import subprocess
import sys
from pathlib import Path

import lcm
import numpy as np
from conftest import shot_result_message
from retherm.aom_command_t import aom_command_t
from retherm.engine_status_t import engine_status_t
from retherm.loop_timing_t import loop_timing_t
from retherm.monitor import Monitor, trace_path
from retherm.shot_result_t import shot_result_t
from retherm.trace_io import read_trace_csv
from retherm.transport import ENGINE_STATUS, SHOT_RESULT, STATE_NAMES

ROOT = Path(__file__).resolve().parents[2]


def status(state, shot_id=0, fault=0, reason="", source_id=42):
    m = engine_status_t()
    m.source_id, m.state, m.shot_id, m.fault, m.fault_reason = source_id, state, shot_id, fault, reason
    m.timing = loop_timing_t()
    return m.encode()


def result(shot_id, outcome, n=5, fault=0, reason=""):
    trace = {
        "t_ms": [float(k - 2) for k in range(n)],
        "temperature_c": [math.nan, math.nan] + [20.0 + 0.5 * k for k in range(n - 2)],
        "reference_c": [math.nan, math.nan] + [20.0 + 0.25 * k for k in range(n - 2)],
        "power_mw": [0.0, 0.0] + [10.0 + k for k in range(n - 2)],
        "state": [aom_command_t.STATE_CALIBRATING] * 2 + [aom_command_t.STATE_CONTROLLING] * (n - 2),
    }
    return shot_result_message(shot_id, outcome, trace if n else None, fault=fault, reason=reason)


def test_monitor_prints_changes_and_results_and_writes_traces(tmp_path):
    lc = lcm.LCM("memq://")
    text = io.StringIO()
    mon = Monitor(lc, tmp_path / "traces", text, clock=lambda: 0.0)
    cal, ctrl, fault_state = (
        aom_command_t.STATE_CALIBRATING,
        aom_command_t.STATE_CONTROLLING,
        aom_command_t.STATE_FAULT,
    )
    lc.publish(ENGINE_STATUS, status(aom_command_t.STATE_IDLE, shot_id=1))
    lc.publish(ENGINE_STATUS, status(aom_command_t.STATE_IDLE, shot_id=1))  # no change: not printed
    lc.publish(ENGINE_STATUS, status(cal, 7))
    lc.publish(ENGINE_STATUS, status(ctrl, 7))
    done = result(7, shot_result_t.OUTCOME_DONE)
    lc.publish(SHOT_RESULT, done.encode())
    lc.publish(ENGINE_STATUS, b"\x00garbage")
    lc.publish(ENGINE_STATUS, status(fault_state, 8, engine_status_t.FAULT_ABORTED, "aborted by the operator"))
    lc.publish(
        SHOT_RESULT,
        result(
            8, shot_result_t.OUTCOME_FAULT, fault=engine_status_t.FAULT_ABORTED, reason="aborted by the operator"
        ).encode(),
    )
    lc.publish(SHOT_RESULT, result(9, shot_result_t.OUTCOME_REJECTED, n=0, reason="engine busy").encode())
    lc.publish(SHOT_RESULT, result(7, shot_result_t.OUTCOME_DONE).encode())  # the 4th: not handled with shots=3
    s = mon.run(shots=3, timeout_s=5.0)
    lines = text.getvalue().splitlines()
    assert all(re.match(r"^\d\d:\d\d:\d\d\.000 ", line) for line in lines)  # the clock's time of each line
    body = [line.split(" ", 1)[1] for line in lines]
    trace7, trace8 = tmp_path / "traces" / "shot-7.csv", tmp_path / "traces" / "shot-8.csv"
    assert body == [
        "engine 42: IDLE",
        "engine 42: CALIBRATING (shot 7)",
        "engine 42: CONTROLLING (shot 7)",
        "shot 7 DONE: t_rise 31.25 ms, M 7.50 %, T_ratio 100.25 %, peak power 61.50 mW, pid",
        f"  trace {trace7} (5 rows)",
        "engine 42: FAULT (shot 8; aborted: aborted by the operator)",
        "shot 8 FAULT: t_rise 31.25 ms, M 7.50 %, T_ratio 100.25 %, peak power 61.50 mW, pid;"
        " fault aborted: aborted by the operator",
        f"  trace {trace8} (5 rows)",
        "shot 9 REJECTED: engine busy",
    ]
    assert [o.outcome for o in s.shots] == ["DONE", "FAULT", "REJECTED"] and not s.all_done
    assert s.status_changes == 4 and s.undecodable == 1 and s.traces == [trace7, trace8]
    back = read_trace_csv(trace7)
    for k in ("t_ms", "temperature_c", "reference_c", "power_mw"):
        assert np.array_equal(back[k], np.asarray(getattr(done, k), dtype=np.float32), equal_nan=True), k
    assert list(back["state"]) == [STATE_NAMES[v] for v in done.state]
    mon.close()


def test_trace_path_never_overwrites(tmp_path):
    assert trace_path(tmp_path, 3) == tmp_path / "shot-3.csv"
    (tmp_path / "shot-3.csv").write_text("x")
    (tmp_path / "shot-3-2.csv").write_text("x")
    assert trace_path(tmp_path, 3) == tmp_path / "shot-3-3.csv"


def test_unwritable_trace_stops_the_monitor(tmp_path):
    lc = lcm.LCM("memq://")
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    mon = Monitor(lc, blocker / "traces", io.StringIO())
    lc.publish(SHOT_RESULT, result(7, shot_result_t.OUTCOME_DONE).encode())
    lc.publish(SHOT_RESULT, result(8, shot_result_t.OUTCOME_DONE).encode())
    s = mon.run(shots=2, timeout_s=2.0)
    assert len(s.shots) == 1 and "cannot write the trace of shot 7" in s.write_error
    mon.close()


def test_monitor_tool_usage_and_timeout(tmp_path):
    from conftest import random_lcm_url

    def tool(*args):
        return subprocess.run(
            [sys.executable, str(ROOT / "tools/monitor.py"), *args], capture_output=True, text=True, timeout=30
        )

    r = tool("--help")
    assert r.returncode == 0 and "Exit status" in r.stdout and "lcm-logplayer" in r.stdout
    r = tool("--lcm-url", "udpm://224.0.0.1:7667?ttl=1")
    assert r.returncode == 2 and "is not allowed" in r.stderr
    r = tool("--shots", "0")
    assert r.returncode == 2 and "--shots must be at least 1" in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    r = tool("--out", str(blocker / "traces"), "--timeout-s", "0.2")  # refused at start, not at the first shot
    assert r.returncode == 2 and "cannot be created" in r.stderr, r.stderr
    url = random_lcm_url()
    r = tool("--lcm-url", url, "--shots", "1", "--timeout-s", "0.3")  # nobody publishes there
    assert r.returncode == 3, r.stdout + r.stderr
    assert "only 0 of 1 shot results within 0.3 s" in r.stderr
    r = tool("--lcm-url", url, "--timeout-s", "0.2")  # just listening: nothing seen is not a failure
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"monitor: listening on {url} for 0.2 s" in r.stdout and "0 shot results" in r.stdout


def test_nothing_but_results_and_status_is_heard():
    """The monitor listens to two channels only: AOM commands and OA samples are not its business."""
    lc = lcm.LCM("memq://")
    mon = Monitor(lc, None, io.StringIO())
    lc.publish("RETHERM_AOM_COMMAND", b"\x00" * 60)
    lc.publish(SHOT_RESULT, result(1, shot_result_t.OUTCOME_DONE).encode())
    s = mon.run(shots=1, timeout_s=2.0)
    assert s.undecodable == 0 and len(s.shots) == 1 and s.all_done
    mon.close()
