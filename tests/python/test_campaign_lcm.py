"""A campaign over LCM: the real engine and plant processes, 2 sites x 2 aims, recorded with lcm-logger."""

from __future__ import annotations

import json
import os

import lcm
import numpy as np
import pytest
from conftest import campaign_plan_with_a_bad_site, stalled, write_test_config
from retherm.aom_command_t import aom_command_t
from retherm.campaign import cli, report
from retherm.campaign.lcm_runner import log_files
from retherm.campaign.log_identification import identify_campaign_logs
from retherm.campaign.sim_runner import run_sim
from retherm.campaign.store import load_campaign
from retherm.campaign_progress_t import campaign_progress_t
from retherm.shot_result_t import shot_result_t
from retherm.transport import AOM_COMMAND, CAMPAIGN_PROGRESS, SHOT_RESULT, ShotOutcome

pytestmark = pytest.mark.lcm


def relaxed(tmp_path, name):
    return write_test_config(tmp_path / name, name)


def test_campaign_over_lcm_treats_every_aim_on_every_site_and_records_it(build_dir, lcm_url, tmp_path):
    out = tmp_path / "campaign"
    configs = [relaxed(tmp_path, "paper_pid.toml"), relaxed(tmp_path, "model_based.toml")]
    rc = cli.main(
        [
            "--sites",
            "2",
            "--aims",
            "30,50",
            "--noise-c",
            "0",
            "--seed",
            "3",
            "--duration-ms",
            "120",
            "--lcm-url",
            lcm_url,
            "--out",
            str(out),
            "--no-progress",
            "--no-report",
            *[a for c in configs for a in ("--config", str(c))],
        ]
    )
    assert rc == 0, (out / "logs").glob("*/*.log")
    camp = load_campaign(out)
    assert len(camp.shots) == 8 and all(s.outcome == "DONE" for s in camp.shots)
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["mode"] == "lcm" and set(meta["engine"]) == {"paper_pid", "model_based"}
    # each config's two engines (one per site), and the host stalls they reported when they stopped
    for e in meta["engine"].values():
        assert e["engines"] == 2 and e["cycles"] > 0 and e["host_stalls"] >= e["host_stalls_over_1ms"] >= 0
        assert len(e["host_stalls_per_engine"]) == 2 and sum(e["host_stalls_per_engine"]) == e["host_stalls"]

    # The configs are interleaved site by site, the order rotating: site 1 paper_pid then model_based, site 2
    # model_based then paper_pid; each (site, config) has its own engine and its own recording.
    order = [("paper_pid", 0), ("model_based", 0), ("model_based", 1), ("paper_pid", 1)]
    assert [(s.config, s.site_index) for s in camp.shots] == [o for o in order for _ in (30, 50)]
    assert [p.name for p in log_files(out, "model_based")] == ["band001.lcmlog", "band002.lcmlog"]
    # every result and AOM command in the recording; the campaign's traces are the results the engine published
    stalled_ids = set()  # shots whose own timing shows a host stall: recorded, not compared with the simulation
    for label in ("paper_pid", "model_based"):
        results, max_power, progress = {}, 0.0, []
        for path in log_files(out, label):
            log = lcm.EventLog(str(path), "r")
            for ev in log:
                if ev.channel == SHOT_RESULT:
                    m = shot_result_t.decode(ev.data)
                    results[m.shot_id] = m
                elif ev.channel == AOM_COMMAND:
                    max_power = max(max_power, aom_command_t.decode(ev.data).power_mw)
                elif ev.channel == CAMPAIGN_PROGRESS:
                    progress.append(campaign_progress_t.decode(ev.data))
            log.close()
        assert max_power <= 120.0
        # the campaign's progress for a console: a start and an end per shot, counted over every config
        firsts = [2 * k for k, o in enumerate(order) for _ in (0,) if o[0] == label]  # shots done before each segment
        assert [(p.config, p.shots_done, p.shots_total, p.label) for p in progress] == [
            (label, done, 8, "campaign") for f in firsts for a in (0, 1) for done in (f + a, f + a + 1)
        ]
        assert {(p.site_index, p.aim_c) for p in progress} == {(i, a) for i in (0, 1) for a in (30.0, 50.0)}
        assert progress[-1].faults == 0 and not progress[-1].finished
        done = [m for m in results.values() if m.outcome == shot_result_t.OUTCOME_DONE]
        stalled_ids |= {m.shot_id for m in done if stalled(ShotOutcome.from_message(m))}
        shots = camp.of(label)
        assert len(done) == len(shots)
        for m, s in zip(sorted(done, key=lambda m: m.shot_id), shots):
            assert m.aim_c == s.aim_c
            assert np.array_equal(np.asarray(m.power_mw, dtype=np.float32), s.trace["power_mw"])
            assert np.array_equal(
                np.asarray(m.temperature_c, dtype=np.float32), s.trace["temperature_c"], equal_nan=True
            )

    # the paper's PID beside the lock-step simulation of the same sites (noise-free): the step is locked to the
    # probe, the command reaches the laser ~0.1 ms later (LCM both ways), a host stall can add more
    shots = camp.of("paper_pid") if not os.environ.get("RETHERM_SANITIZED") else []  # an instrumented engine
    # (make sanitize: ASan/TSan slow every step) is judged on safety and recording, not on its timing
    sims = run_sim(
        configs[0].read_text(),
        "paper_pid",
        [(s.site_index, s.site, s.aim_c, 1) for s in shots],
        0.0,
        120.0,
        20.0,
        workers=1,
    )
    print(f"{len([s for s in shots if s.shot_id in stalled_ids])} of {len(shots)} PID shots hit by a host stall")
    for s, sim in zip(shots, sims):
        if s.shot_id in stalled_ids:  # seen under load: M 12.3 % against 5.6 % in the simulation
            continue
        assert s.figures.t_rise_ms == pytest.approx(sim.figures.t_rise_ms, abs=2.0), (s.site, s.aim_c)
        assert s.figures.overshoot_pct == pytest.approx(sim.figures.overshoot_pct, abs=2.0), (s.site, s.aim_c)
    # the model-based controller reaches 99 % of the rise before the PID at every site and aim where it ran;
    # where the loop's dead time was above its bound or irregular (a loaded host: the window's p99 over 850 us,
    # or over 5 % of its commands a stall's) the PID ran the shot or took it over, and the result says why
    for pid, mb in zip(camp.of("paper_pid"), camp.of("model_based")):
        assert (pid.site, pid.aim_c) == (mb.site, mb.aim_c)
        assert mb.controller in ("model_based", "pid_dead_time", "model_based_then_pid"), mb.controller
        if mb.controller == "model_based":
            assert mb.figures.t99_ms < pid.figures.t99_ms, (mb.site, mb.aim_c)
    ran = sum(mb.controller == "model_based" for mb in camp.of("model_based"))
    print(f"{ran} of 4 model-based shots ran model-based (the others: the dead time above its bound)")

    # identification from the campaign's own logs: every shot it kept is a data set of a known site. Noise-free,
    # BJ recovers the site up to the timing the 1 kHz model does not have (the command reaches the laser ~0.1 ms
    # after the step; the probe's own clock): the PID's shots excite the site over tens of ms and give kappa to
    # a few % and tau to a few % (5.6 % seen at tau 13 ms); the model-based controller's 2-3 ms pulse at full
    # power, then a hold, leaves tau to that pulse and its timing (seen over LCM: tau 5-25 % off, kappa within
    # 8.5 %; in the lock-step simulation both are exact): tau is not judged on those shots
    ident = identify_campaign_logs(out, ("bj",))
    fitted = {f.shot_id for f in ident.fits}
    assert fitted <= {s.shot_id for s in camp.shots}
    # the reader leaves out a DONE shot a host stall slipped (sysid.lcmlog.stall), nothing else
    assert len(fitted) == len(camp.shots) - sum(ident.skipped[c].get("stalled", 0) for c in ident.skipped)
    for f in ident.fits if not os.environ.get("RETHERM_SANITIZED") else []:  # accuracy: not of an instrumented run
        pid = f.config == "paper_pid"
        assert abs(f.kappa_rel_err) < (0.05 if pid else 0.15), f
        if pid:  # seen over LCM: up to 5.6 % at the fastest site (tau 13 ms), where 0.1 ms of delay weighs most
            assert abs(f.tau_rel_err) < 0.10, f

    # the report builds from it, with the identification from its logs
    md, html = report.write_report(out)
    text = md.read_text()
    assert "## 6. Identification from the campaign's own logs" in text and "fig_log_validation.png" in text
    bj_paper = next(r for r in ident.summary() if r["config"] == "paper_pid")
    assert f"| paper_pid | BJ | {bj_paper['shots']} |" in text
    assert "http://" not in html.read_text() and html.read_text().count("data:image/png;base64,") >= 5


def test_a_plant_failing_mid_campaign_leaves_every_shot_treated_written(build_dir, lcm_url, tmp_path, capsys):
    out = tmp_path / "campaign"
    config = relaxed(tmp_path, "paper_pid.toml")
    argv = ["--lcm-url", lcm_url, "--out", str(out), "--noise-c", "0", "--duration-ms", "60", "--config", str(config)]
    args, plan, argv = campaign_plan_with_a_bad_site(argv)
    assert cli.run_plan(args, plan, argv) == 3  # the plant of the third site exits on its range
    err = capsys.readouterr().err
    assert "plant_bad exited during the campaign" in err and "writing the 2 shots treated so far" in err
    camp = load_campaign(out)
    assert [s.site.name for s in camp.shots] == ["band001", "band002"]
    meta = json.loads((out / "campaign.json").read_text())
    assert (meta["status"], meta["shots"], meta["shots_planned"]) == ("failed", 2, 3)
    assert "plant_bad exited" in meta["error"]
    # the shots in shots.csv are the results the engine published, as lcm-logger recorded them
    results = []
    for path in log_files(out, "paper_pid"):
        log = lcm.EventLog(str(path), "r")
        results += [shot_result_t.decode(ev.data) for ev in log if ev.channel == SHOT_RESULT]
        log.close()
    assert sorted(m.shot_id for m in results) == sorted({s.shot_id for s in camp.shots} | stalled_ids(camp))
    for s in camp.shots:
        m = next(m for m in results if m.shot_id == s.shot_id)
        assert np.array_equal(np.asarray(m.power_mw, dtype=np.float32), s.trace["power_mw"])


def stalled_ids(camp) -> set[int]:
    """The shot ids of the attempts a host stall stopped (repeated; their shot ids precede the kept one)."""
    return {s.shot_id - k for s in camp.shots for k in range(1, s.attempts)}
