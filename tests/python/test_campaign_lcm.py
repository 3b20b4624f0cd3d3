"""A campaign over LCM: the real engine and plant processes, 2 sites x 2 aims, recorded with lcm-logger."""

from __future__ import annotations

import json

import lcm
import numpy as np
import pytest
from conftest import HOST_STALL_FAULTS, campaign_plan_with_a_bad_site, write_test_config
from retherm.aom_command_t import aom_command_t
from retherm.campaign import cli, report
from retherm.campaign.lcm_runner import log_files
from retherm.campaign.log_identification import identify_campaign_logs
from retherm.campaign.sim_runner import run_sim
from retherm.campaign.store import load_campaign
from retherm.campaign_progress_t import campaign_progress_t
from retherm.shot_result_t import shot_result_t
from retherm.sysid import lcmlog
from retherm.transport import AOM_COMMAND, CAMPAIGN_PROGRESS, SHOT_RESULT, ShotOutcome
from witnessed import describe, measure, record, sanitized_probe_gap, shot_window

pytestmark = pytest.mark.lcm


def relaxed(tmp_path, name):
    return write_test_config(tmp_path / name, name)


# The paper's PID over LCM against the lock-step simulation of the same sites (noise-free): the step is locked
# to the probe, the command reaches the laser 0.1-0.3 ms later (LCM both ways). RISE_TOL_MS, M_TOL_PCT: see
# docs/performance.md (the spread over LCM on a quiet host, with a margin). A shot the witness saw a host stall
# in is not compared (recorded as such); one it saw none in fails the test at once if it is off. At least
# MIN_COMPARED of the 4 must be compared, else the campaign is run again, which only witnessed stalls cause.
RISE_TOL_MS, M_TOL_PCT, MIN_COMPARED = 2.0, 2.0, 2
# The true dose at laser-off (the plant's truth) against the engine's measured one, noise-free: the lag of the
# 3-sample mean and the dead time move the integral by ~1 ms of a 120 ms shot, the overshoot's peak between
# samples adds a little (seen: see the run's printout)
DOSE_TOL_REL = 0.10
PLAN = ["--sites", "2", "--aims", "30,50", "--noise-c", "0", "--seed", "3", "--duration-ms", "120"]


def test_campaign_over_lcm_treats_every_aim_on_every_site_and_records_it(build_dir, lcm_url, tmp_path, witness):
    configs = [relaxed(tmp_path, "paper_pid.toml"), relaxed(tmp_path, "model_based.toml")]

    def run(i):
        out = tmp_path / f"a{i}" / "campaign"  # the label of its progress messages
        argv = [*PLAN, "--lcm-url", lcm_url, "--out", str(out), "--no-progress", "--no-report"]
        rc = cli.main([*argv, *[a for c in configs for a in ("--config", str(c))]])
        # 0: every shot DONE; 1: a shot ended in another fault (after the campaign's own repeats of a host
        # stall's, judged below); anything else: the campaign failed
        if rc not in (0, 1):  # what stopped it: campaign.json's error (CI, 2026-12-21: an ASan run exited 3, untraced)
            meta = json.loads((out / "campaign.json").read_text()) if (out / "campaign.json").exists() else {}
            logs = {str(p.relative_to(out)): p.read_text()[-2000:] for p in out.glob("logs/*/*.log")}
            raise AssertionError(f"campaign exit {rc}: {meta.get('error')!r}; status {meta.get('status')!r}; {logs}")
        return out

    recorded = {}  # (config, shot id) -> the shot_result_t the log has

    def checked(out):
        """What must hold on every attempt (never repeated): the limit, the records, the order, the logs."""
        camp = load_campaign(out)
        assert len(camp.shots) == 8
        # a healthy shot ends DONE or, after the campaign's repeats, on a host stall's fault; never another
        assert all(s.outcome == "DONE" or s.fault in HOST_STALL_FAULTS for s in camp.shots), [
            (s.config, s.site.name, s.aim_c, s.outcome, s.fault, s.reason) for s in camp.shots
        ]
        meta = json.loads((out / "campaign.json").read_text())
        assert meta["mode"] == "lcm" and set(meta["engine"]) == {"paper_pid", "model_based"}
        # each config's two engines (one per site), and the host stalls they reported when they stopped
        for e in meta["engine"].values():
            assert e["engines"] == 2 and e["cycles"] > 0 and e["host_stalls"] >= e["host_stalls_over_1ms"] >= 0
            assert len(e["host_stalls_per_engine"]) == 2 and sum(e["host_stalls_per_engine"]) == e["host_stalls"]
        # The configs are interleaved site by site, the order rotating: site 1 paper_pid then model_based,
        # site 2 model_based then paper_pid; each (site, config) has its own engine and its own recording.
        order = [("paper_pid", 0), ("model_based", 0), ("model_based", 1), ("paper_pid", 1)]
        assert [(s.config, s.site_index) for s in camp.shots] == [o for o in order for _ in (30, 50)]
        assert [p.name for p in log_files(out, "model_based")] == ["band001.lcmlog", "band002.lcmlog"]
        # every result and AOM command in the recording; the campaign's traces are the results the engine
        # published
        recorded.clear()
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
            assert 0.0 < max_power <= 120.0
            # the campaign's progress for a console: a start and an end per shot, counted over every config
            firsts = [2 * k for k, o in enumerate(order) for _ in (0,) if o[0] == label]  # shots done before
            assert [(p.config, p.shots_done, p.shots_total, p.label) for p in progress] == [
                (label, done, 8, "campaign") for f in firsts for a in (0, 1) for done in (f + a, f + a + 1)
            ]
            assert {(p.site_index, p.aim_c) for p in progress} == {(i, a) for i in (0, 1) for a in (30.0, 50.0)}
            assert not progress[-1].finished
            shots = camp.of(label)
            kept = [results[s.shot_id] for s in shots]
            assert all(m.outcome == shot_result_t.OUTCOME_DONE for m in kept) == all(s.outcome == "DONE" for s in shots)
            for m, s in zip(kept, shots):
                recorded[(label, s.shot_id)] = m
                assert m.aim_c == s.aim_c
                assert np.array_equal(np.asarray(m.power_mw, dtype=np.float32), s.trace["power_mw"])
                assert np.array_equal(
                    np.asarray(m.temperature_c, dtype=np.float32), s.trace["temperature_c"], equal_nan=True
                )
                assert 0.0 <= m.peak_power_mw <= 120.0
        return camp

    def stall_in(label, shot_id):
        return witness.saw(*shot_window(ShotOutcome.from_message(recorded[(label, shot_id)])))

    sims = run_sim(
        configs[0].read_text(),
        "paper_pid",
        [(i, s, a, 1) for i, s in enumerate(cli._plan(cli.parser().parse_args(PLAN)).sites) for a in (30.0, 50.0)],
        0.0,
        120.0,
        20.0,
        workers=1,
    )
    compared = []

    def checked_and_compared(out):
        """The records (never repeated), then every PID shot the witness saw no stall in against the
        simulation: a shot off without a stall fails at once."""
        camp = checked(out)
        compared.clear()
        for s, sim in zip(camp.of("paper_pid"), sims):
            assert (s.site_index, s.aim_c) == (sim.site_index, sim.aim_c)
            seen = stall_in("paper_pid", s.shot_id)
            if s.outcome != "DONE" or seen:
                record("not_compared", shot=f"{s.site.name} {s.aim_c}", why=describe(seen) or s.reason)
                continue
            compared.append(s)
            assert s.figures.t_rise_ms == pytest.approx(sim.figures.t_rise_ms, abs=RISE_TOL_MS), (s.site, s.aim_c)
            assert s.figures.overshoot_pct == pytest.approx(sim.figures.overshoot_pct, abs=M_TOL_PCT), (s.site, s.aim_c)
            # the true dose from the plant's truth (noise-free probe, exact calibration): the engine's measured
            # dose up to the loop's timing, a few %
            assert s.true_dose == pytest.approx(s.dose, rel=DOSE_TOL_REL), (s.site, s.aim_c, s.dose, s.true_dose)

    def figures(out):
        camp = load_campaign(out)
        # every shot DONE (the campaign itself repeats a shot a host stall faulted, up to its attempts)
        assert all(s.outcome == "DONE" for s in camp.shots), [(s.site.name, s.aim_c, s.reason) for s in camp.shots]
        assert len(compared) >= MIN_COMPARED, f"only {len(compared)} of 4 PID shots without a witnessed stall"
        return out

    out_dir = measure(witness, run, figures, checked_and_compared)
    camp = load_campaign(out_dir)  # `compared` is the returned attempt's: measure ran its safety, then its figures
    print(f"{len(compared)} of 4 PID shots compared with the simulation (the others: a witnessed host stall)")
    # the model-based controller reaches 99 % of the rise before the PID at every site and aim where it ran;
    # where the loop's dead time was above its bound or irregular (a loaded host: the window's p99 over 850 us,
    # or over 5 % of its commands a stall's) the PID ran the shot or took it over, and the result says why
    for pid, mb in zip(camp.of("paper_pid"), camp.of("model_based")):
        assert (pid.site, pid.aim_c) == (mb.site, mb.aim_c)
        assert mb.controller in ("model_based", "pid_dead_time", "model_based_then_pid"), mb.controller
        if mb.controller == "model_based" and not (
            stall_in("model_based", mb.shot_id) or stall_in("paper_pid", pid.shot_id)
        ):
            assert mb.figures.t99_ms < pid.figures.t99_ms, (mb.site, mb.aim_c)
    ran = sum(mb.controller == "model_based" for mb in camp.of("model_based"))
    print(f"{ran} of 4 model-based shots ran model-based (the others: the dead time above its bound)")

    # identification from the campaign's own logs: every shot it kept is a data set of a known site. Noise-free,
    # BJ recovers the site up to the timing the 1 kHz model does not have (the command reaches the laser ~0.1 ms
    # after the step; the probe's own clock): the PID's shots excite the site over tens of ms and give kappa to
    # a few % and tau to a few % (5.6 % seen at tau 13 ms); the model-based controller's 2-3 ms pulse at full
    # power, then a hold, leaves tau to that pulse and its timing (seen over LCM: tau 5-25 % off, kappa within
    # 8.5 %; in the lock-step simulation both are exact): tau is not judged on those shots
    ident = identify_campaign_logs(out_dir, ("bj",))
    fitted = {f.shot_id for f in ident.fits}
    assert fitted <= {s.shot_id for s in camp.shots}
    # the reader leaves out a DONE shot a host stall slipped (sysid.lcmlog.stall), nothing else, and only one
    # the witness saw a stall in
    assert len(fitted) == len(camp.shots) - sum(ident.skipped[c].get("stalled", 0) for c in ident.skipped)
    for s in camp.shots:
        if s.shot_id not in fitted:
            read = lcmlog.read_logs(log_files(out_dir, s.config))
            why = [m for m in read.messages if m.startswith(f"{s.site.name}.lcmlog: shot {s.shot_id}: skipped")]
            excuse = sanitized_probe_gap(" ".join(why))
            assert stall_in(s.config, s.shot_id) or excuse, (
                f"{s.config} {s.site.name} {s.aim_c}: skipped without a stall: {why}"
            )
            if excuse:
                record("not_compared", shot=f"{s.config} {s.site.name} {s.aim_c} (identification)", why=excuse)
    for f in ident.fits:
        if stall_in(f.config, f.shot_id):
            continue
        pid = f.config == "paper_pid"
        assert abs(f.kappa_rel_err) < (0.05 if pid else 0.15), f
        if pid:  # seen over LCM: up to 5.6 % at the fastest site (tau 13 ms), where 0.1 ms of delay weighs most
            assert abs(f.tau_rel_err) < 0.10, f

    # the report builds from it, with the identification from its logs
    md, html = report.write_report(out_dir)
    text = md.read_text()
    assert "## 6. Identification from the campaign's own logs" in text and "fig_log_validation.png" in text
    assert (
        "### The thermal dose at laser-off" in text
        and "| paper_pid | 50.0 | 2 | true |" in text
        and "fig_dose.png" in text
    )
    print("true / measured dose of the compared PID shots:", [round(s.true_dose / s.dose, 4) for s in compared])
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
