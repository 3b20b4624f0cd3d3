"""The engine's own logs, end to end: a real engine and plant over LCM udpm
(ttl=0, a test-only group and port) recorded by lcm-logger, then read back
as identification data, identified by tools/identify.py --lcm-log, and
replayed with lcm-logplayer into tools/monitor.py with no engine running."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import random_lcm_url, write_test_config
from retherm.processes import ProcessGroup
from retherm.sysid import lcmlog
from retherm.trace_io import read_trace_csv
from retherm.transport import (
    AOM_COMMAND,
    SHOT_RESULT,
    STATE_NAMES,
    EngineClient,
    ShotOutcome,
)
from witnessed import shot

pytestmark = pytest.mark.lcm

ROOT = Path(__file__).resolve().parents[2]
TAU_MS, KAPPA, NOISE_C = 20.0, 0.553, 0.3  # the plant's site (the paper's Fig. 8, second site) and probe noise
COOL_S = 0.25  # between shots the plant's one site cools back to room temperature (12 tau), where calibration
# assumes it: a shot started warm would be calibrated wrongly and its data would misstate the site


@dataclass
class Recording:
    log: Path
    outcomes: list  # every result the client received, in order (host-stall repeats included)
    stalled: list  # the attempts repeated after a stall the witness saw (a DONE one may have slipped)
    source_id: int  # the engine's


def shot_until_clean(witness, client, log: Path, aim_c, shot_id, outcomes, stalled):
    """A 200 ms shot through the repeat rule (witnessed.shot). With the tests' relaxed limits a host stall can
    let a shot finish on a record that slipped, which the log reader skips as stalled (sysid.lcmlog.stall: a
    step on an old OA sample, two steps, or the probe's samples, too far apart). Judged by that rule on the log
    itself (lcm-logger stamps each event on arrival; it flushes every 100 ms): a figure of the host's timing,
    repeated only after a stall the witness saw; a shot that slipped on a quiet host fails at once."""

    def not_slipped(out):
        client.spin(0.02)  # the last commands
        time.sleep(COOL_S)
        logged = [s for s in lcmlog.read_shots(log) if s.shot_id == shot_id]
        assert logged, f"shot {shot_id} is not in the log"
        why = lcmlog.stall(logged[-1])
        assert not why, why

    tried: list[ShotOutcome] = []
    shot(witness, client, aim_c, 200.0, not_slipped, cool_s=COOL_S, outcomes=tried, shot_id=shot_id)
    outcomes.extend(tried)
    stalled.extend(tried[:-1])


@pytest.fixture(scope="module")
def recording(tmp_path_factory, build_dir, witness) -> Recording:
    d = tmp_path_factory.mktemp("recording")
    url = random_lcm_url()
    config = write_test_config(d / "config_test.toml")
    log = d / "run.lcmlog"
    outcomes: list[ShotOutcome] = []
    stalled: list[ShotOutcome] = []
    with ProcessGroup(d) as group:
        group.start_logger(log, url)
        group.start_engine(config, url, extra=["--status-hz", "50"])
        group.start_plant(TAU_MS, KAPPA, url, noise_c=NOISE_C, seed=3)
        client = EngineClient(url)
        client.wait_for_status(5.0)
        time.sleep(0.1)
        for i, aim in enumerate((35.0, 40.0, 45.0)):
            shot_until_clean(witness, client, log, aim, 100 + i, outcomes, stalled)
        client.request_shot(40.0, duration_ms=500.0, shot_id=200)
        client.spin(0.05)  # under way
        client.abort()
        aborted = client.wait_result(200, 3.0)
        assert aborted is not None
        outcomes.append(ShotOutcome.from_message(aborted))
        client.reset()
        client.spin(0.05)
        outcomes.append(client.shot(85.0, 50.0, shot_id=300))  # rejected: aim out of range
        # Corrupt events on a retherm channel, as the logger records them (nothing else decodes this channel).
        client.lc.publish(SHOT_RESULT, b"\x00 not a shot result")
        client.lc.publish(SHOT_RESULT, aborted.encode()[:300])  # truncated
        client.spin(0.3)  # lcm-logger flushes every 100 ms
        source_id = client.status.source_id
        codes = group.close()
    assert codes == {"plant": 0, "engine": 0, "lcm-logger": 0}, [p.read_text() for p in d.glob("*.log")]
    clean = [o for o in outcomes if o.outcome == "DONE" and not any(o is x for x in stalled)]
    assert len(clean) == 3, [(o.shot_id, o.outcome, o.reason, o.timing["sample_age_max_us"]) for o in outcomes]
    return Recording(log, outcomes, stalled, source_id)


def done_by_name(rec: Recording) -> dict[str, ShotOutcome]:
    """The DONE shots by the name the reader gives their data sets (a repeated id gets (2), (3) ...)."""
    out, seen = {}, Counter()
    for o in rec.outcomes:
        if o.outcome == "DONE":
            seen[o.shot_id] += 1
            out[f"run.lcmlog:shot{o.shot_id}" + (f"({seen[o.shot_id]})" if seen[o.shot_id] > 1 else "")] = o
    return out


def test_data_sets_of_the_log_are_the_traces_the_client_received(recording):
    res = lcmlog.read_logs(recording.log)
    by_name = done_by_name(recording)
    names = [d.name for d in res.datasets]
    # every shot that finished cleanly is a data set; only an attempt a witnessed stall slipped may be skipped
    clean = [n for n, o in by_name.items() if not any(o is x for x in recording.stalled)]
    assert set(clean) <= set(names) <= set(by_name) and names == [n for n in by_name if n in names]
    for d in res.datasets:
        o = by_name[d.name]
        tr = o.trace
        k0 = int(np.flatnonzero(tr["t_ms"] == 0.0)[0])  # loop start, after the calibration rows
        assert k0 >= 1 and np.all(np.isnan(tr["temperature_c"][:k0]))
        assert np.array_equal(d.power_mw, tr["power_mw"][k0:])  # the commanded power, float32 for float32
        # the start temperature: the leading zero-power samples from loop start, else the first one
        # (the PID's first command is zero when noise puts the first reading above the start temperature)
        lead = max(int(np.argmax(tr["power_mw"][k0:] != 0.0)), 1)
        start = np.mean(tr["temperature_c"][k0 : k0 + lead])
        assert np.array_equal(d.delta_t_c, tr["temperature_c"][k0:] - start)
        assert np.array_equal(d.t_s, tr["t_ms"][k0:] * 1e-3) and d.n_samples == 201
        meta = d.metadata
        assert (meta["shot_id"], meta["aim_c"], meta["outcome"], meta["controller_used"], meta["utime"]) == (
            o.shot_id,
            o.aim_c,
            "DONE",
            o.controller,
            o.utime,
        )
        assert meta["source_id"] == recording.source_id
        check = meta["aom_check"]  # the engine's commands in the log say the same as its trace
        assert check["status"] == "agree" and check["mismatched"] == 0 and check["rows"] == len(tr["t_ms"])
        assert check["commands"] >= 0.9 * check["rows"]  # a datagram the logger lost on a loaded host is only missing


def test_faulted_rejected_and_stalled_shots_are_skipped_and_counted(recording):
    res = lcmlog.read_logs(recording.log)
    want = Counter(
        f"fault:{o.fault}" if o.outcome == "FAULT" else "rejected" for o in recording.outcomes if o.outcome != "DONE"
    )
    assert want["fault:aborted"] == 1 and want["rejected"] == 1  # and any host-stall faults the client saw
    by_name = done_by_name(recording)
    skipped_done = [n for n in by_name if n not in {d.name for d in res.datasets}]
    assert all(any(by_name[n] is x for x in recording.stalled) for n in skipped_done)
    if skipped_done:
        want["stalled"] = len(skipped_done)
    assert res.skipped == want
    assert res.shots == len(recording.outcomes)
    assert any("shot 200: skipped, FAULT (aborted: aborted by the operator)" in m for m in res.messages)
    assert sum("skipped, stalled: " in m for m in res.messages) == len(skipped_done)


def test_corrupt_events_are_counted_not_fatal(recording):
    res = lcmlog.read_logs(recording.log)
    assert res.undecodable == Counter({SHOT_RESULT: 2})
    assert res.undecodable[AOM_COMMAND] == 0 and res.damage == []
    assert len(res.datasets) >= 2  # the clean shots at least


def test_identify_cli_recovers_the_plants_site_from_the_log(recording, tmp_path):
    out = tmp_path / "models.json"
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools/identify.py"),
            "--lcm-log",
            str(recording.log),
            "--out",
            str(out),
            "--select",
            "bj",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    names = [d.name for d in lcmlog.read_logs(recording.log).datasets]
    n = len(recording.outcomes)
    assert f"identify: {n} shots in 1 log(s): {len(names)} became data sets, {n - len(names)} skipped" in r.stdout
    doc = json.loads(out.read_text())
    assert [d["name"] for d in doc["datasets"]] == names
    assert doc["failed"] == {} and all("bj" in d["models"] for d in doc["datasets"])
    by_name = done_by_name(recording)
    for d in doc["datasets"]:
        if any(by_name[d["name"]] is x for x in recording.stalled):
            continue  # an attempt a witnessed host stall slipped, which the reader may still take: no claim on it
        bj = d["models"]["bj"]
        # One 200 ms closed-loop shot of the paper's PID with 0.3 degC probe noise. The same engine code in
        # lock-step simulation (SimulateShot, the noisy calibration included), 1000 shots of this site at these
        # aims, gives BJ a largest |relative error| of 3.2 % in tau and 5.8 % in kappa (kappa's is mostly the OA
        # scale calibrated from 9 noisy pulses, which no structure removes); the real processes add the
        # command's ~0.1 ms way to the laser, which the model lacks (about 1 % in tau with a noise-free plant).
        # Hence 6 % and 8 %: what one shot can give, not looser.
        assert bj["tau_ms"] == pytest.approx(TAU_MS, rel=0.06), d["name"]
        assert bj["kappa"] == pytest.approx(KAPPA, rel=0.08), d["name"]


def test_replayed_log_into_the_monitor_gives_the_shots_and_their_traces(recording, tmp_path):
    url = random_lcm_url()  # nothing runs there: no engine, no plant
    out_dir = tmp_path / "replayed"
    n = len(recording.outcomes)
    mon = subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "tools/monitor.py"),
            "--lcm-url",
            url,
            "--out",
            str(out_dir),
            "--shots",
            str(n),
            "--timeout-s",
            "30",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = mon.stdout.readline()  # subscribed
        assert first.startswith(f"monitor: listening on {url}"), first + mon.stderr.read()
        with ProcessGroup(tmp_path) as group:
            group.start_logplayer(recording.log, url, speed=4.0, channels="^RETHERM_(SHOT_RESULT|ENGINE_STATUS)$")
            rest, err = mon.communicate(timeout=60)
    finally:
        if mon.poll() is None:
            mon.kill()
            mon.communicate()
    # exit 1: the log has a FAULT and a REJECTED shot (0 only if every shot was DONE)
    assert mon.returncode == 1, first + rest + err
    text = first + rest
    for o in recording.outcomes:
        line = f"shot {o.shot_id} {o.outcome}"
        if o.outcome != "REJECTED":  # an aborted shot may not have reached the aim: no t_rise, no T_ratio

            def f(v, unit):
                return f"{v:.2f} {unit}" if np.isfinite(v) else "n/a"

            line += (
                f": t_rise {f(o.t_rise_ms, 'ms')}, M {f(o.overshoot_pct, '%')}, T_ratio {f(o.t_ratio_pct, '%')},"
                f" peak power {f(o.peak_power_mw, 'mW')}, pid"
            )
        assert line in text, text
    assert "engine " in text and "CONTROLLING (shot 100)" in text
    assert f"monitor: {n} shot results" in text  # it stops there, before the corrupt events at the end of the log
    seen: Counter = Counter()
    for o in recording.outcomes:
        if o.outcome == "REJECTED":
            continue
        seen[o.shot_id] += 1
        k = seen[o.shot_id]
        back = read_trace_csv(out_dir / (f"shot-{o.shot_id}.csv" if k == 1 else f"shot-{o.shot_id}-{k}.csv"))
        for key in ("t_ms", "temperature_c", "reference_c", "power_mw"):
            # 9 digits in the CSV: every float32 of the engine's trace comes back as itself
            assert np.array_equal(back[key].astype(np.float32), o.trace[key].astype(np.float32), equal_nan=True), key
        assert list(back["state"]) == [STATE_NAMES[int(s)] for s in o.trace["state"]]
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(
        f"shot-{sid}.csv" if k == 1 else f"shot-{sid}-{k}.csv" for sid, c in seen.items() for k in range(1, c + 1)
    )
