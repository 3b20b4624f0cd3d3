"""Data sets from engine logs (retherm.sysid.lcmlog), on logs written here
with lcm.EventLog from constructed messages: no processes."""

from __future__ import annotations

import importlib.util
import json
from collections import Counter
from pathlib import Path

import lcm
import numpy as np
import pytest
import retherm as rt
import retherm.sysid as sid
from conftest import shot_result_message
from retherm.aom_command_t import aom_command_t
from retherm.engine_status_t import engine_status_t
from retherm.oa_sample_t import oa_sample_t
from retherm.shot_result_t import shot_result_t
from retherm.sysid import lcmlog
from retherm.trace_io import write_trace_csv
from retherm.transport import AOM_COMMAND, OA_SAMPLE, SHOT_RESULT, ShotOutcome

CAL, CTRL, DONE, FAULT, IDLE = (
    aom_command_t.STATE_CALIBRATING,
    aom_command_t.STATE_CONTROLLING,
    aom_command_t.STATE_DONE,
    aom_command_t.STATE_FAULT,
    aom_command_t.STATE_IDLE,
)


def simulated_trace(tau_ms=20.0, kappa=0.553, aim_c=40.0, noise_c=0.3, seed=1, config=None, duration_ms=120.0):
    """The engine's own trace of a simulated shot (float32 values, as published)."""
    cfg = config or rt.EngineConfig.Paper()
    probe = rt.OaProbeParams()
    probe.grueneisen = cfg.calibration.grueneisen
    probe.noise_c = noise_c
    probe.seed = seed
    r = rt.SimulateShot(cfg, rt.ThermalSiteParams(tau_ms, kappa, 20.0), probe, rt.ShotRequest(1, aim_c, duration_ms))
    assert r.record.fault == rt.Fault.kNone
    return {k: np.asarray(v) for k, v in r.record.trace.items()}


def result_message(
    shot_id, trace, utime, outcome=shot_result_t.OUTCOME_DONE, fault=0, reason="", aim_c=40.0, sample_age_max_us=900.0
):
    return shot_result_message(
        shot_id,
        outcome,
        trace,
        utime=utime,
        aim_c=aim_c,
        fault=fault,
        reason=reason,
        controller_reason="pid: configured",
        sample_age_max_us=sample_age_max_us,
    )


def aom_message(seq, shot_id, power, state, utime, source_id):
    m = aom_command_t()
    m.utime, m.seq, m.source_id, m.shot_id = utime, seq, source_id, shot_id
    m.power_mw, m.drive_level, m.state = float(power), 0.5 if power else 0.0, state
    return m


class LogWriter:
    """An engine's traffic, written as lcm-logger would: one AOM command per
    control period (the trace's rows, then DONE or FAULT until idle), the
    result after the shot's last command."""

    def __init__(self, path, source_id):
        self.log = lcm.EventLog(str(path), "w")
        self.source_id = source_id
        self.seq = 1000
        self.utime = 5_000_000  # the engine's CLOCK_MONOTONIC, us
        self.stamp = 1_700_000_000_000_000  # the logger's time stamps, Unix us
        self.oa_samples = True  # False: a recording of the engine's channels only
        self.oa_seq = 1

    def event(self, channel, data):
        self.stamp += 300
        self.log.write_event(self.stamp, channel, data)

    def idle(self, periods, shot_id=0, state=IDLE):
        for _ in range(periods):
            self.command(shot_id, 0.0, state)

    def command(self, shot_id, power, state, publish=True, late_us=0, probe_silent_us=0):
        """One period: its AOM command, then an OA sample (`probe_silent_us`: the probe published none for
        that long before it, on the logger's clock)."""
        self.utime += 1000 + late_us
        self.seq += 1
        if publish:
            self.event(AOM_COMMAND, aom_message(self.seq, shot_id, power, state, self.utime, self.source_id).encode())
        if self.oa_samples:  # the period's three pulses, after the probe's silence (pulses it never sent)
            missed = round(probe_silent_us * 3e-3)
            self.oa_seq += missed
            self.stamp += probe_silent_us
            for k in range(3):
                o = oa_sample_t()
                o.seq, o.utime = self.oa_seq, self.utime - 1000 + round((k + 1) * 1e3 / 3) + probe_silent_us
                o.amplitude, o.pulse_energy_uj = 1.0, 1.0
                self.oa_seq += 1
                self.event(OA_SAMPLE, o.encode())

    def shot(
        self, shot_id, trace, lost_rows=(), power_of_row=None, publish_aom=True, late_rows=None, silent=None, **result
    ):
        """The commands of `trace`'s rows (except `lost_rows`; `late_rows`:
        row -> us later than the 1 ms period; `silent`: row -> us the probe
        published nothing before that row's sample), then the result."""
        for i, (p, st) in enumerate(zip(trace["power_mw"], trace["state"])):
            if power_of_row and i in power_of_row:
                p = power_of_row[i]
            self.command(
                shot_id,
                p,
                int(st),
                publish=publish_aom and i not in lost_rows,
                late_us=(late_rows or {}).get(i, 0),
                probe_silent_us=(silent or {}).get(i, 0),
            )
        m = result_message(shot_id, trace, self.utime, **result)
        self.event(SHOT_RESULT, m.encode())
        last = DONE if result.get("outcome", shot_result_t.OUTCOME_DONE) == shot_result_t.OUTCOME_DONE else FAULT
        self.idle(5, shot_id, last)  # the engine stays DONE/FAULT with the shot's id until the next shot or RESET
        return m

    def close(self):
        self.log.close()


def loop_part(trace):
    """Independently of the reader: the rows from loop start, the rise over the first of them."""
    k0 = int(np.flatnonzero(trace["t_ms"] == 0.0)[0])
    assert trace["power_mw"][k0] != 0.0  # the laser is on at once: the first sample is the start temperature
    return trace["power_mw"][k0:], trace["temperature_c"][k0:] - trace["temperature_c"][k0]


@pytest.fixture(scope="module")
def traces():
    return [simulated_trace(20.0, 0.553, 40.0, seed=s) for s in (1, 2, 3, 4, 5)]


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory, traces):
    d = tmp_path_factory.mktemp("logs")
    a = LogWriter(d / "a.lcmlog", source_id=111)
    a.idle(3)
    a.shot(5, traces[0])
    aborted = {k: v[:50].copy() for k, v in traces[1].items()}
    a.shot(
        6,
        aborted,
        outcome=shot_result_t.OUTCOME_FAULT,
        fault=engine_status_t.FAULT_ABORTED,
        reason="aborted by the operator",
    )
    a.idle(3)
    a.event(
        SHOT_RESULT,
        result_message(
            7,
            None,
            a.utime,
            outcome=shot_result_t.OUTCOME_REJECTED,
            reason="shot.aim_c = 85 is invalid: must be in (20, 70)",
        ).encode(),
    )
    a.shot(8, traces[2], power_of_row={60: float(traces[2]["power_mw"][60]) + 0.01})
    a.event(SHOT_RESULT, b"\x00not a shot result")
    good = aom_message(1, 9, 1.0, CTRL, a.utime, 111).encode()
    a.event(AOM_COMMAND, good[:-5])  # truncated
    a.event(AOM_COMMAND, good + b"\x00")  # trailing byte
    a.event("SOMEONE_ELSES_CHANNEL", b"\x00\x01")  # not ours: neither read nor counted
    n9 = len(traces[3]["t_ms"])
    a.shot(9, traces[3], lost_rows=(0, 30, n9 - 1))  # the logger missed three commands
    a.shot(10, traces[4], publish_aom=False)  # recorded without the AOM channel
    a.idle(3)
    a.shot(5, traces[1])  # the same id again
    a.close()
    b = LogWriter(d / "b.lcmlog", source_id=222)
    b.shot(5, traces[2])
    b.close()
    return d / "a.lcmlog", d / "b.lcmlog"


def test_every_finished_shot_becomes_the_data_set_of_its_trace(two_logs, traces):
    res = lcmlog.read_logs(two_logs)
    names = [d.name for d in res.datasets]
    assert names == ["a.lcmlog:shot5", "a.lcmlog:shot9", "a.lcmlog:shot10", "a.lcmlog:shot5(2)", "b.lcmlog:shot5"]
    for d, tr in zip(res.datasets, (traces[0], traces[3], traces[4], traces[1], traces[2])):
        u, y = loop_part(tr)
        assert np.array_equal(d.power_mw, u) and np.array_equal(d.delta_t_c, y)
        assert d.ts_s == pytest.approx(1e-3, rel=1e-12) and d.t_s[0] == 0.0 and d.n_samples == len(tr["t_ms"]) - 2
    first = res.datasets[0]
    assert first.path == str(two_logs[0])
    meta = {k: first.metadata[k] for k in ("shot_id", "aim_c", "outcome", "controller_used", "source_id", "utime")}
    assert meta == {
        "shot_id": 5,
        "aim_c": 40.0,
        "outcome": "DONE",
        "controller_used": "pid",
        "source_id": 111,
        "utime": first.metadata["utime"],
    }
    assert first.metadata["aom_check"]["status"] == "agree"
    assert first.metadata["aom_check"]["commands"] == len(traces[0]["t_ms"])
    assert res.datasets[-1].metadata["source_id"] == 222
    assert res.shots == 8 and res.logs == [str(p) for p in two_logs]


def test_faulted_rejected_and_disagreeing_shots_are_skipped_by_reason(two_logs):
    res = lcmlog.read_logs(two_logs)
    assert res.skipped == Counter({"fault:aborted": 1, "rejected": 1, "aom_mismatch": 1})
    text = "\n".join(res.messages)
    assert "a.lcmlog: shot 6: skipped, FAULT (aborted: aborted by the operator)" in text
    assert "a.lcmlog: shot 7: skipped, rejected (shot.aim_c = 85 is invalid" in text
    # the disagreement names the row, its time and both powers
    assert "a.lcmlog: shot 8: skipped, its trace and its AOM commands disagree: 1 of 123 AOM commands" in text
    assert "first at row 60 (t = 58 ms)" in text
    assert "a.lcmlog: shot 10: not cross-checked: no AOM command of shot 10 before its result" in text
    assert list(res.errors) == ["a.lcmlog:shot8"]  # wrong data is a failure, a fault or rejection is not
    assert "first at row 60" in res.errors["a.lcmlog:shot8"]
    summary = res.summary()
    assert "8 shots in 2 log(s): 5 became data sets, 3 skipped (aom_mismatch 1, fault:aborted 1, rejected 1)" in summary


def test_lost_commands_are_counted_not_a_disagreement(two_logs, traces):
    res = lcmlog.read_logs(two_logs)
    check = next(d for d in res.datasets if d.name == "a.lcmlog:shot9").metadata["aom_check"]
    n = len(traces[3]["t_ms"])
    assert check == {
        "status": "agree",
        "rows": n,
        "commands": n - 3,
        "missing": 3,
        "mismatched": 0,
        "max_power_diff_mw": 0.0,
        "max_step_interval_ms": 1.0,
        "max_step_interval_row": 1,
        "detail": "",
    }
    assert next(d for d in res.datasets if d.name == "a.lcmlog:shot10").metadata["aom_check"]["status"] == "unchecked"


def test_logs_of_the_same_file_name_are_told_apart_by_their_path(tmp_path, traces):
    for d in ("day1", "day2"):
        (tmp_path / d).mkdir()
        w = LogWriter(tmp_path / d / "run.lcmlog", source_id=1)
        w.shot(4, traces[0])
        w.close()
    res = lcmlog.read_logs([tmp_path / "day1" / "run.lcmlog", tmp_path / "day2" / "run.lcmlog"])
    assert [d.name for d in res.datasets] == [f"{tmp_path}/day1/run.lcmlog:shot4", f"{tmp_path}/day2/run.lcmlog:shot4"]


def test_commands_lost_at_both_ends_of_the_blocks_still_align(tmp_path, traces):
    n = len(traces[0]["t_ms"])
    w = LogWriter(tmp_path / "lossy.lcmlog", source_id=5)
    w.shot(4, traces[0], lost_rows=(0, 1, 2, n - 2, n - 1))  # both calibration rows and both ends of the loop
    w.close()
    (d,) = lcmlog.read_logs(tmp_path / "lossy.lcmlog").datasets
    assert d.metadata["aom_check"] == {
        "status": "agree",
        "rows": n,
        "commands": n - 5,
        "missing": 5,
        "mismatched": 0,
        "max_power_diff_mw": 0.0,
        "max_step_interval_ms": 1.0,
        "max_step_interval_row": 3,
        "detail": "",
    }


def test_a_restarted_engine_reusing_a_shot_id_is_told_apart(tmp_path, traces):
    w = LogWriter(tmp_path / "restart.lcmlog", source_id=1)
    w.shot(4, traces[0])
    w.source_id, w.seq = 2, 0  # a new engine process: another source id, its sequence from 0
    w.idle(10)
    w.shot(4, traces[1], power_of_row={40: 1.0})
    w.close()
    res = lcmlog.read_logs(tmp_path / "restart.lcmlog")
    assert [d.metadata["source_id"] for d in res.datasets] == [1]
    assert res.skipped == Counter({"aom_mismatch": 1})
    assert "first at row 40" in res.errors["restart.lcmlog:shot4(2)"]


def test_shots_that_stalled_are_skipped_with_the_stall_named(tmp_path, traces):
    w = LogWriter(tmp_path / "stalls.lcmlog", source_id=5)
    w.shot(1, traces[0], late_rows={51: 1900})  # 2.9 ms between two steps: within the limit, used
    w.shot(2, traces[1], late_rows={51: 3000})  # 4 ms: the loop missed three periods
    w.shot(3, traces[2], sample_age_max_us=5506.0)  # a step ran on a 5.5 ms old sample: the probe stalled
    w.close()
    res = lcmlog.read_logs(tmp_path / "stalls.lcmlog")
    assert [d.name for d in res.datasets] == ["stalls.lcmlog:shot1"]
    assert res.datasets[0].metadata["aom_check"]["max_step_interval_ms"] == pytest.approx(2.9)
    assert res.skipped == Counter({"stalled": 2})
    assert (
        "stalls.lcmlog: shot 2: skipped, stalled: the steps of rows 50 and 51 were 4.00 ms apart (limit 3 ms),"
        " not a uniform 1 kHz record of what the site received"
    ) in res.messages
    assert any(
        "shot 3: skipped, stalled: the loop ran on a 5.51 ms old OA sample (limit 3 ms)" in m for m in res.messages
    )
    assert [d.name for d in lcmlog.read_logs(tmp_path / "stalls.lcmlog", stall_limit_ms=10.0).datasets] == [
        "stalls.lcmlog:shot1",
        "stalls.lcmlog:shot2",
        "stalls.lcmlog:shot3",
    ]


def test_a_shot_the_probe_fell_silent_in_is_skipped_as_stalled(tmp_path, traces):
    # A probe or laser bridge held by the host (benchmarks/bench_plant_stall.py: the plant SIGSTOPped 3-8 ms
    # during the rise) leaves the engine stepping on its clock without samples and the laser applying its
    # commands late, while the loop's own timing stays regular: BJ's tau was 12 % off (median) and up to
    # 47 %. Only the OA samples in the log show it, by the gap in their sequence numbers (the logger's own
    # stalls, which only delay what it receives, do not count).
    w = LogWriter(tmp_path / "silent.lcmlog", source_id=5)
    w.shot(1, traces[0], silent={40: 1300})  # 4 pulses missing, 1.9 ms between two samples: used
    w.shot(2, traces[1], silent={40: 3000})  # 9 missing, 3.6 ms: the probe was held
    w.shot(3, traces[2], silent={2: 3000})  # during the calibration rows too
    w.oa_samples = False
    w.shot(4, traces[3])  # the probe silent for the whole shot
    w.close()
    res = lcmlog.read_logs(tmp_path / "silent.lcmlog")
    assert [d.name for d in res.datasets] == ["silent.lcmlog:shot1"]
    assert res.skipped == Counter({"stalled": 3})
    assert (
        "silent.lcmlog: shot 2: skipped, stalled: the probe's samples stopped for 3.60 ms while the loop ran"
        " (limit 2 ms, two thirds of the loop's: the laser bridge is held with the probe), not a uniform 1 kHz"
        " record of what the site received"
    ) in res.messages
    assert any("shot 3: skipped, stalled: the probe's samples stopped for 3.60 ms" in m for m in res.messages)
    shots = {s.shot_id: s for s in lcmlog.read_shots(tmp_path / "silent.lcmlog")}
    assert shots[1].probe_max_gap_ms == pytest.approx(1.9)  # the logger heard commands meanwhile
    assert shots[4].probe_max_gap_ms > 30.0  # no sample in its whole span
    # a recording of the engine's channels only: no OA sample to judge by, the shot is used
    w = LogWriter(tmp_path / "engine_only.lcmlog", source_id=5)
    w.oa_samples = False
    w.shot(5, traces[4])
    w.close()
    [only] = lcmlog.read_shots(tmp_path / "engine_only.lcmlog")
    assert np.isnan(only.probe_max_gap_ms)
    assert [d.name for d in lcmlog.read_logs(tmp_path / "engine_only.lcmlog").datasets] == ["engine_only.lcmlog:shot5"]
    # pulses never sent, with no command between the samples to tell a logger's stall: the sequence's gap
    oa = np.array([[0, 1, 0], [400, 2, 333], [5000, 20, 6333], [5300, 21, 6666]], dtype=np.int64)
    assert lcmlog.probe_gap_ms(oa, 0, 6000) == pytest.approx(18 * 0.333)
    # the logger stalled: everything came late at once, no number missing, no command between: no gap
    oa = np.array([[0, 1, 0], [400, 2, 333], [5000, 3, 666], [5001, 4, 999]], dtype=np.int64)
    assert lcmlog.probe_gap_ms(oa, 0, 6000, [300, 5000, 5002]) == pytest.approx(0.4)  # the first, normal one


def test_undecodable_events_are_counted_per_channel(two_logs):
    res = lcmlog.read_logs(two_logs)
    assert res.undecodable == Counter({SHOT_RESULT: 1, AOM_COMMAND: 2})
    assert res.damage == []
    assert "3 undecodable events" in res.summary()


def test_shots_of_a_log_are_shot_outcomes(two_logs):
    shots = lcmlog.read_shots(two_logs[0])
    assert [s.shot_id for s in shots] == [5, 6, 7, 8, 9, 10, 5]
    assert all(isinstance(s, ShotOutcome) for s in shots)
    log = lcm.EventLog(str(two_logs[0]))
    first = next(shot_result_t.decode(e.data) for e in log if e.channel == SHOT_RESULT)
    want = ShotOutcome.from_message(first)
    got = shots[0]
    for f in (
        "shot_id",
        "outcome",
        "aim_c",
        "t_rise_ms",
        "overshoot_pct",
        "t_ratio_pct",
        "peak_power_mw",
        "fault",
        "reason",
        "utime",
        "controller",
    ):
        assert getattr(got, f) == getattr(want, f), f
    assert all(np.array_equal(got.trace[k], want.trace[k], equal_nan=True) for k in want.trace)
    assert got.source_id == 111 and got.log_path == str(two_logs[0]) and got.logged_utime > 1.6e15
    rejected = shots[2]
    assert rejected.outcome == "REJECTED" and rejected.aom is None and rejected.source_id == 0
    assert shots[1].outcome == "FAULT" and shots[1].fault == "aborted" and shots[1].source_id == 111


def test_a_damaged_log_is_read_around_the_damage(tmp_path, traces):
    path = tmp_path / "whole.lcmlog"
    w = LogWriter(path, source_id=7)
    w.idle(20)
    w.shot(3, traces[0])
    w.close()
    data = path.read_bytes()
    cut = 20 * 2 * 90  # inside the idle events before the shot
    damaged = tmp_path / "damaged.lcmlog"
    damaged.write_bytes(data[:cut] + b"\xde\xad" * 40 + data[cut:] + data[:50])  # garbage, and a torn last event
    res = lcmlog.read_logs(damaged)
    assert [d.name for d in res.datasets] == ["damaged.lcmlog:shot3"]
    u, y = loop_part(traces[0])
    assert np.array_equal(res.datasets[0].power_mw, u) and np.array_equal(res.datasets[0].delta_t_c, y)
    what = [d.what for d in res.damage]
    assert len(what) == 2 and "not an event" in what[0] and "truncated" in what[1]
    assert res.damage[1].n_bytes == 50


def test_files_that_are_not_logs_are_errors_naming_them(tmp_path):
    junk = tmp_path / "notes.txt"
    junk.write_text("this is not an LCM log\n" * 10)
    with pytest.raises(sid.DataFormatError, match=r"notes.txt: not an LCM log \(no event could be read"):
        lcmlog.read_logs([junk])
    with pytest.raises(sid.DataFormatError, match=r"missing.lcmlog: no such log file"):
        lcmlog.read_logs([tmp_path / "missing.lcmlog"])
    empty = tmp_path / "empty.lcmlog"
    empty.write_bytes(b"")
    res = lcmlog.read_logs(empty)
    assert res.shots == 0 and res.datasets == [] and res.damage == []


@pytest.mark.parametrize("config", ["config/paper_pid.toml", "config/model_based.toml"])
def test_same_data_set_as_the_csv_trace_of_the_same_shot(tmp_path, config):
    """The log path and the trace CSV path (tools/shot.py, tools/monitor.py)
    take the same rows and the same start temperature: equal to the trace's
    float32 precision (the CSV's 9 digits are read back as float64)."""
    cfg = rt.LoadEngineConfigFile(config)
    tr = simulated_trace(35.0, 0.9, 45.0, noise_c=0.5, seed=9, config=cfg, duration_ms=200.0)
    from_log = lcmlog.dataset_from_trace(tr, "x")
    from_csv = sid.read_csv(write_trace_csv(tmp_path / "x.csv", tr))
    assert from_log.n_samples == from_csv.n_samples == 201
    assert np.array_equal(from_log.power_mw, from_csv.power_mw.astype(np.float32))
    assert np.array_equal(from_log.t_s, from_csv.t_s)
    # both rises are differences of the same float32 temperatures, one of them read back from 9 digits
    assert np.max(np.abs(from_log.delta_t_c - from_csv.delta_t_c)) < 1e-5
    assert from_log.delta_t_c[0] == from_csv.delta_t_c[0] == 0.0
    assert from_log.ts_s == from_csv.ts_s


def test_trace_conversion_errors_name_the_data_set():
    tr = simulated_trace()
    bad = {k: v.copy() for k, v in tr.items()}
    bad["power_mw"][0] = 5.0
    with pytest.raises(sid.DataFormatError, match=r"^s1: trace row 0: no temperature while the laser is on"):
        lcmlog.dataset_from_trace(bad, "s1")
    calib_only = {k: v[:2] for k, v in tr.items()}
    with pytest.raises(sid.DataFormatError, match=r"^s2: only 0 sample\(s\) from loop start on"):
        lcmlog.dataset_from_trace(calib_only, "s2")
    late = {k: v.copy() for k, v in tr.items()}
    late["t_ms"] = late["t_ms"] + 1.0
    with pytest.raises(sid.DataFormatError, match=r"^s3: the first measured sample is at t = 1 ms"):
        lcmlog.dataset_from_trace(late, "s3")


def _identify_tool():
    spec = importlib.util.spec_from_file_location("identify", Path(__file__).resolve().parents[2] / "tools/identify.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_identify_cli_on_logs(two_logs, tmp_path, capsys):
    ident = _identify_tool()
    out = tmp_path / "models.json"
    # exit 1: shot 8's trace and AOM commands disagree, a failure; the fault and the rejection are not
    assert ident.main(["--lcm-log", *map(str, two_logs), "--out", str(out), "--select", "oe", "--no-progress"]) == 1
    doc = json.loads(out.read_text())
    names = [d["name"] for d in doc["datasets"] if d["models"]]
    assert names == ["a.lcmlog:shot5", "a.lcmlog:shot9", "a.lcmlog:shot10", "a.lcmlog:shot5(2)", "b.lcmlog:shot5"]
    assert doc["datasets"][0]["metadata"]["shot_id"] == 5 and doc["datasets"][0]["file"] == str(two_logs[0])
    assert list(doc["failed"]) == ["a.lcmlog:shot8"]
    assert doc["lcm_logs"]["skipped"] == {"fault:aborted": 1, "rejected": 1, "aom_mismatch": 1}
    captured = capsys.readouterr()
    assert "identify: 8 shots in 2 log(s): 5 became data sets, 3 skipped" in captured.out
    assert "a.lcmlog: shot 6: skipped, FAULT (aborted" in captured.err
    # closed-loop shots of one site (tau 20 ms, kappa 0.553) with 0.3 degC probe noise, fixed seeds: OE is within
    # 2 % on these three; 5 % checks that the log path yields identifiable data (the accuracy over many shots is
    # benchmarks/bench_closed_loop_id.py's)
    for d in doc["datasets"][:3]:
        m = d["models"]["oe"]
        assert m["tau_ms"] == pytest.approx(20.0, rel=0.05) and m["kappa"] == pytest.approx(0.553, rel=0.05)


def test_identify_cli_log_usage_errors(two_logs, tmp_path):
    ident = _identify_tool()
    out = str(tmp_path / "m.json")
    for argv in (
        [],
        [str(tmp_path), "--lcm-log", str(two_logs[0])],
        ["--lcm-log", str(two_logs[0]), "--columns", "t=t_ms"],
    ):
        with pytest.raises(SystemExit) as exc:
            ident.main([*argv, "--out", out])
        assert exc.value.code == 2
    assert ident.main(["--lcm-log", str(tmp_path / "missing.lcmlog"), "--out", out]) == 2
    empty = tmp_path / "empty.lcmlog"
    empty.write_bytes(b"")
    assert ident.main(["--lcm-log", str(empty), "--out", out, "--no-progress"]) == 2
