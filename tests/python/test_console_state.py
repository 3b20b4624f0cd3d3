"""What the console knows of the engine (retherm.console.state), on the events its bridge makes of
real messages: the link is lost after lost_after_s without a status and nothing stale is shown then;
the OA rate from successive statuses; the live shot from telemetry batches, replaced by the whole
trace and its marks when the result comes; the shot table and its CSV; the fan-out to pages."""

from __future__ import annotations

import asyncio
import json
import math

import numpy as np
import pytest
from conftest import shot_result_message
from retherm.campaign_progress_t import campaign_progress_t
from retherm.console.bridge import ProgressEvent, ResultEvent, StatusEvent, TelemetryEvent, json_floats
from retherm.console.hub import DROPPED, Hub, encode
from retherm.console.shots import ShotRow, ShotTable, peak_time_ms
from retherm.console.state import ConsoleState
from retherm.engine_status_t import engine_status_t
from retherm.shot_result_t import shot_result_t
from retherm.trace_io import read_trace_csv
from retherm.transport import ShotOutcome


def status(utime_us: int, oa_samples: int, state: int = 0, fault: int = 0, reason: str = "") -> engine_status_t:
    m = engine_status_t()
    m.utime, m.oa_samples, m.state, m.fault, m.fault_reason = utime_us, oa_samples, state, fault, reason
    m.latency_p50_us, m.latency_p99_us, m.latency_max_us = 8.0, 90.0, math.nan
    return m


def trace(n: int = 20) -> dict:
    t = np.arange(n, dtype=float) - 3
    temp = np.where(t < 0, np.nan, 20.0 + 2.0 * np.maximum(t, 0))
    temp[10] = 60.0  # the peak, at t = 7 ms
    return {
        "t_ms": t,
        "temperature_c": temp,
        "reference_c": np.where(t < 0, np.nan, 21.0),
        "power_mw": np.where(t < 0, 0.0, 30.0),
        "state": np.where(t < 0, 1, 2),
        "dose": np.where(t < 0, 0.0, 0.125 * np.maximum(t, 0)),  # float32-exact
    }


def result_event(shot_id: int, outcome=shot_result_t.OUTCOME_DONE, tr=None, reason="") -> ResultEvent:
    m = shot_result_message(shot_id, outcome, tr, reason=reason)
    return ResultEvent(ShotRow.from_outcome(ShotOutcome.from_message(m), received_unix_s=1.5e9))


def telemetry(shot_id: int, tr: dict, lo: int, hi: int) -> TelemetryEvent:
    cols = {c: json_floats(tr[c][lo:hi]) for c in ("t_ms", "temperature_c", "reference_c", "power_mw", "dose")}
    return TelemetryEvent(shot_id, lo, state=[int(v) for v in tr["state"][lo:hi]], dropped=0, **cols)


def test_the_engine_is_lost_after_lost_after_s_without_a_status_and_nothing_stale_is_kept():
    st = ConsoleState(lost_after_s=0.5)
    assert st.snapshot(0.0)["link"]["reason"] == "no engine status heard yet"
    [msg] = st.handle(StatusEvent(status(1_000_000, 0), 10.0, 0.0, 0), now=10.0)
    assert msg["type"] == "status" and msg["link"]["connected"] and msg["status"]["state"] == "IDLE"
    assert msg["status"]["latency_max_us"] is None  # no NaN in JSON
    assert st.check_link(10.5) == []  # 0.5 s: not yet
    [lost] = st.check_link(10.51)
    assert lost == {
        "type": "link",
        "link": {
            "connected": False,
            "status_age_s": pytest.approx(0.51),
            "reason": "no engine status for 0.5 s (limit 0.5 s)",
        },
    }
    assert st.status is None and st.snapshot(10.6)["status"] is None
    assert st.check_link(11.0) == []  # said once
    st.handle(StatusEvent(status(2_000_000, 10), 11.0, 0.0, 0), now=11.0)
    assert st.link.connected and st.status["oa_rate_hz"] is None  # no rate across a loss


def test_the_oa_rate_comes_from_successive_statuses():
    st = ConsoleState()
    st.handle(StatusEvent(status(1_000_000, 3000), 1.0, 0.0, 0), now=1.0)
    [m] = st.handle(StatusEvent(status(1_100_000, 3300), 1.1, 0.0, 0), now=1.1)
    assert m["status"]["oa_rate_hz"] == pytest.approx(3000.0)
    [m] = st.handle(StatusEvent(status(1_100_000, 3300, state=4), 1.1, 0.0, 4), now=1.1)  # a state change
    assert m["status"]["oa_rate_hz"] == pytest.approx(3000.0) and m["status"]["laser_state"] == "FAULT"


def test_the_interlocks_reach_the_page_with_the_status_and_never_as_nan():
    st = ConsoleState()
    m = status(1_000_000, 0)
    m.interlock_required, m.readiness = True, engine_status_t.READINESS_STANDBY
    m.key_on, m.key_armed, m.estop_released, m.foot_switch, m.interlock_age_ms = True, True, False, True, 3.25
    [msg] = st.handle(StatusEvent(m, 1.0, 0.0, 0), now=1.0)
    shown = {k: msg["status"][k] for k in ("interlock_required", "readiness", "key_on", "key_armed")}
    assert shown == {"interlock_required": True, "readiness": "STANDBY", "key_on": True, "key_armed": True}
    assert not msg["status"]["estop_released"] and msg["status"]["foot_switch"]
    assert msg["status"]["interlock_age_ms"] == 3.25
    m = status(1_100_000, 0)  # no interlock message ever: -1 ms, passed on as such; READY by its name
    m.readiness, m.interlock_age_ms = engine_status_t.READINESS_READY, -1.0
    [msg] = st.handle(StatusEvent(m, 1.1, 0.0, 0), now=1.1)
    assert msg["status"]["readiness"] == "READY" and msg["status"]["interlock_age_ms"] == -1.0
    assert not msg["status"]["interlock_required"]
    m.interlock_age_ms = math.nan
    [msg] = st.handle(StatusEvent(m, 1.2, 0.0, 0), now=1.2)
    assert msg["status"]["interlock_age_ms"] is None
    json.loads(encode(st.snapshot(1.2)))


def test_a_shot_stopped_by_the_interlocks_is_a_row_of_its_own_with_its_reason_and_trace():
    st = ConsoleState()
    [m] = st.handle(
        result_event(7, shot_result_t.OUTCOME_STOPPED, tr=trace(), reason="interlock: foot switch released"),
        now=1.0,
    )
    row = m["shot"]
    assert row["outcome"] == "STOPPED" and row["fault"] == "none"
    assert row["reason"] == "interlock: foot switch released"
    assert row["csv"] == "/api/shots/7.csv" and m["trace"]["ended"] and m["trace"]["shot_id"] == 7


def test_the_live_shot_grows_by_batches_then_the_result_makes_it_whole_with_its_marks():
    st = ConsoleState()
    tr = trace()
    [m] = st.handle(telemetry(5, tr, 0, 8), now=1.0)
    assert m["type"] == "telemetry" and m["first_index"] == 0 and m["temperature_c"][0] is None
    st.handle(telemetry(5, tr, 8, 12), now=1.02)
    assert st.live["shot_id"] == 5 and len(st.live["t_ms"]) == 12 and not st.live["ended"]
    [res] = st.handle(result_event(5, tr=tr), now=1.1)
    assert res["type"] == "result" and res["shot"]["shot_id"] == 5 and res["shot"]["outcome"] == "DONE"
    live = res["trace"]
    assert live["ended"] and len(live["t_ms"]) == 20  # the result's trace, whole
    assert live["marks"] == {
        "aim_c": 40.0,
        "t_rise_ms": 31.25,
        "peak_t_ms": 7.0,
        "peak_temperature_c": 43.0,
        "overshoot_pct": 7.5,
        "dose_target": 0.0,
    }
    assert live["dose"] == json_floats(tr["dose"])  # the dose so far, row by row, as the result carries it
    assert res["shot"]["dose"] == 0.0 and res["shot"]["dose_reached"] is False
    st.handle(telemetry(6, tr, 0, 3), now=2.0)  # the next shot replaces it
    assert st.live["shot_id"] == 6 and len(st.live["t_ms"]) == 3
    json.loads(encode(st.snapshot(2.0)))  # all of it is JSON


def test_a_rejection_is_a_row_with_its_reason_and_leaves_the_drawing_alone():
    st = ConsoleState()
    st.handle(telemetry(5, trace(), 0, 8), now=1.0)
    [m] = st.handle(
        result_event(9, shot_result_t.OUTCOME_REJECTED, reason="shot.aim_c = 85 is invalid: must be in (20, 70)"),
        now=1.1,
    )
    assert m["trace"] is None and st.live["shot_id"] == 5
    row = m["shot"]
    assert row["outcome"] == "REJECTED" and row["reason"] == "shot.aim_c = 85 is invalid: must be in (20, 70)"
    assert row["csv"] is None and row["rows"] == 0 and row["m_fit_pct"] is None


def test_the_table_keeps_the_newest_and_a_row_downloads_as_the_trace_csv(tmp_path):
    table = ShotTable(capacity=2)
    for sid in (1, 2, 3):
        table.add(result_event(sid, tr=trace()).row)
    assert [r.shot_id for r in table.rows()] == [2, 3] and table.get(1) is None
    row = table.get(3)
    assert row.as_json()["csv"] == "/api/shots/3.csv" and math.isfinite(row.m_fit_pct)
    path = tmp_path / "shot_3.csv"
    path.write_text(row.csv_text())
    back = read_trace_csv(path)
    assert np.array_equal(back["t_ms"], trace()["t_ms"])
    assert np.array_equal(back["temperature_c"], trace()["temperature_c"], equal_nan=True)
    assert list(back["state"][:4]) == ["CALIBRATING"] * 3 + ["CONTROLLING"]
    assert np.array_equal(back["dose"], trace()["dose"])  # the CSV's dose column


def test_the_peak_time_is_taken_from_loop_start_on():
    assert peak_time_ms([-2, -1, 0, 1, 2], [99, 99, 20, 25, 22]) == 1.0
    assert math.isnan(peak_time_ms([-2, -1], [20.0, 21.0]))


def test_a_page_that_falls_behind_is_dropped_not_waited_for():
    async def run():
        hub = Hub(queue_size=4)
        slow, fast = hub.join(), hub.join()
        for i in range(3):
            hub.broadcast({"type": "link", "i": i})
            await fast.get()
        assert len(hub) == 2 and slow.qsize() == 3
        hub.broadcast({"type": "link", "i": 3})  # the slow page's queue is full: it is dropped
        assert len(hub) == 1 and hub.dropped_pages == 1
        assert [slow.get_nowait() for _ in range(4)][-1] is DROPPED
        with pytest.raises(ValueError):  # NaN is never sent as JSON
            hub.broadcast({"x": math.nan})

    asyncio.run(run())


def test_a_campaigns_progress_is_passed_on_and_kept_for_pages_that_connect_later():
    st = ConsoleState()
    p = campaign_progress_t()
    p.label, p.config, p.site, p.site_index, p.aim_c = "20261220-campaign", "paper_pid", "s03", 3, math.nan
    p.shots_done, p.shots_total, p.faults, p.repeats = 7, 40, 1, 2
    [m] = st.handle(ProgressEvent(p), now=1.0)
    assert m == {
        "type": "progress",
        "progress": {
            "label": "20261220-campaign",
            "config": "paper_pid",
            "shots_done": 7,
            "shots_total": 40,
            "site": "s03",
            "site_index": 3,
            "aim_c": None,
            "faults": 1,
            "repeats": 2,
            "finished": False,
        },
    }
    assert st.snapshot(2.0)["progress"] == m["progress"]
