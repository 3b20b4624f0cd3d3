"""Campaigns through the bindings: sites, seeds, figures against the engine's own, the directory round trip."""

from __future__ import annotations

import csv
import json
import math
import re
import signal
import subprocess
import sys

import numpy as np
import pytest
from conftest import campaign_plan_with_a_bad_site
from retherm import _core
from retherm.campaign import cli, sites, stats
from retherm.campaign.report.build import write_report
from retherm.campaign.shot import CampaignError
from retherm.campaign.sim_runner import run_sim
from retherm.campaign.store import CampaignFormatError, load_campaign
from retherm.processes import REPO

PAPER = REPO / "config" / "paper_pid.toml"
MODEL_BASED = REPO / "config" / "model_based.toml"


def test_sim_figures_agree_with_the_engines_own_metrics():
    band = sites.paper_band_sites(6, seed=3)
    jobs = [(i, s, a, 100 + 10 * i + j) for i, s in enumerate(band) for j, a in enumerate((30.0, 45.0))]
    shots = run_sim(PAPER.read_text(), "paper", jobs, noise_c=0.5, duration_ms=200.0, start_c=20.0, workers=1)
    cfg = _core.LoadEngineConfigFile(str(PAPER))
    b = _core.SimulateShotBatch(
        cfg,
        [s.tau_ms for _, s, _, _ in jobs],
        [s.kappa_c_per_mw for _, s, _, _ in jobs],
        [a for _, _, a, _ in jobs],
        [seed for *_, seed in jobs],
        0.5,
        200.0,
    )
    col = list(_core.SHOT_BATCH_COLUMNS).index
    for shot, row in zip(shots, b):
        assert shot.outcome == "DONE"
        # the engine's t_rise / M / T_ratio (C++, online) and the figures of the trace it published (Python)
        assert shot.figures.t_rise_ms == pytest.approx(row[col("t_rise_ms")], abs=1e-3)
        assert shot.figures.overshoot_pct == pytest.approx(row[col("overshoot_pct")], abs=1e-3)
        assert shot.figures.t_ratio_pct == pytest.approx(row[col("t_ratio_pct")], abs=1e-3)
        assert shot.figures.peak_power_mw == pytest.approx(row[col("peak_power_mw")], abs=1e-3)
        # one rule for t99 (FirstCrossingMs), up to the published trace's float32
        assert shot.true_figures.t99_ms == pytest.approx(row[col("t99_ms")], abs=1e-4)
        assert shot.figures.peak_power_mw <= cfg.limits.power_max_mw


def test_parallel_and_serial_runs_are_identical():
    band = sites.paper_band_sites(50, seed=4)
    jobs = [(i, s, 40.0, 7 + i) for i, s in enumerate(band)] * 5  # 250 shots: the pool path
    a = run_sim(MODEL_BASED.read_text(), "mb", jobs, 0.5, 100.0, 20.0, workers=2)
    b = run_sim(MODEL_BASED.read_text(), "mb", jobs, 0.5, 100.0, 20.0, workers=1)
    assert [s.figures for s in a] == [s.figures for s in b]
    assert all(np.array_equal(x.trace["power_mw"], y.trace["power_mw"]) for x, y in zip(a, b))


def test_campaign_cli_sim_writes_a_directory_that_reads_back(tmp_path):
    out = tmp_path / "c"
    rc = cli.main(
        [
            "--sim",
            "--sites",
            "4",
            "--aims",
            "30,50",
            "--seed",
            "5",
            "--out",
            str(out),
            "--no-progress",
            "--no-report",
            "--config",
            str(PAPER),
            "--config",
            str(MODEL_BASED),
        ]
    )
    assert rc == 0
    camp = load_campaign(out)
    assert camp.configs() == ["paper_pid", "model_based"]
    assert len(camp.shots) == 4 * 2 * 2
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["configs"][0]["sha256"] and meta["mode"] == "sim" and meta["seed"] == 5
    a, b = camp.of("paper_pid"), camp.of("model_based")
    # the same sites, aims and probe seeds for every config
    assert [(s.site, s.aim_c, s.seed) for s in a] == [(s.site, s.aim_c, s.seed) for s in b]
    # the 1 kHz trace: the calibration's steps (9 samples for the paper's PID, 36 for the model-based
    # controller, 3 a step) and 200 controlled ones
    rows = {"paper_pid": 3 + 200, "model_based": 12 + 200}
    for s in camp.shots:
        assert s.outcome == "DONE" and s.true_temperature_c is not None
        assert len(s.trace["t_ms"]) == rows[s.config], s.config
        assert np.nanmax(s.trace["power_mw"]) <= 120.0
    # the stats in campaign.json are those of the shots read back
    st = stats.config_stats(a, 120.0)
    assert meta["stats"][0]["table2"]["t_rise_ms"]["mean"] == pytest.approx(st.table2["t_rise_ms"].mean)
    # the model-based controller is faster than the paper's PID at every site and aim
    assert all(y.figures.t99_ms < x.figures.t99_ms for x, y in zip(a, b))
    assert cli.main(["--sim", "--sites", "2", "--out", str(out), "--no-progress", "--no-report"]) == 2  # no overwrite


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--aims", "30,abc"], "comma-separated"),
        (["--aims", "30,90"], "would reject the shot at 90"),
        (["--sites", "0"], "--sites must be >= 1"),
        (["--config", "/nonexistent.toml"], "nonexistent"),
        (["--dose", "-1"], "--dose must be a finite thermal dose >= 0"),
        (["--dose", "nan"], "--dose must be a finite thermal dose >= 0"),
        (["--aims", "40", "--dose", "500"], "shot.dose_target = 500 cannot be reached at shot.aim_c = 40"),
    ],
)
def test_campaign_cli_refuses_bad_input_with_a_clear_message(tmp_path, capsys, argv, message):
    assert cli.main(["--sim", "--out", str(tmp_path / "x"), "--no-progress", "--no-report", *argv]) == 2
    assert message in capsys.readouterr().err


def test_sites_from_truth_and_models_files(tmp_path):
    truth = tmp_path / "truth.csv"
    truth.write_text("name,tau_ms,kappa\nsite_0000.csv,20.5,0.6\nsite_0001.csv,40.0,1.1\nsite_0002.csv,9.0,0.4\n")
    got = sites.truth_sites(truth)
    assert [(s.name, s.tau_ms, s.kappa_c_per_mw) for s in got] == [
        ("site_0000", 20.5, 0.6),
        ("site_0001", 40.0, 1.1),
        ("site_0002", 9.0, 0.4),
    ]
    assert len(sites.truth_sites(truth, n=2, seed=1)) == 2
    models = tmp_path / "models.json"
    models.write_text(
        json.dumps(
            {
                "datasets": [
                    {"name": "a.csv", "models": {"bj": {"tau_ms": 12.0, "kappa": 0.5, "flags": []}}},
                    {
                        "name": "b.csv",
                        "models": {"bj": {"tau_ms": 99.0, "kappa": 0.5, "flags": ["tau_poorly_determined"]}},
                    },
                    {"name": "c.csv", "models": {"oe": {"tau_ms": 30.0, "kappa": 0.9, "flags": []}}},
                ]
            }
        )
    )
    assert [(s.name, s.tau_ms) for s in sites.model_sites(models)] == [("a", 12.0)]  # flagged and non-BJ left out
    bad = tmp_path / "bad.csv"
    bad.write_text("name,tau_ms,kappa\nx,-1,0.5\n")
    with pytest.raises(sites.SiteSourceError, match=r"bad.csv, line 2 \(site .x.\): tau_ms out of the plant.s range"):
        sites.truth_sites(bad)
    with pytest.raises(sites.SiteSourceError, match="not a models file"):
        sites.model_sites(truth)
    band = sites.paper_band_sites(500, seed=2)
    taus = np.array([s.tau_ms for s in band])
    kap = np.array([s.kappa_c_per_mw for s in band])
    assert taus.min() >= 7.27 and taus.max() <= 77.65 and kap.min() >= 0.33 and kap.max() <= 1.86
    assert np.all(np.abs(kap - (17.33e-3 * taus + 0.36)) <= 0.2 + 1e-12)


def test_a_broken_campaign_directory_names_the_file(tmp_path):
    out = tmp_path / "c"
    assert cli.main(["--sim", "--sites", "1", "--aims", "40", "--out", str(out), "--no-progress", "--no-report"]) == 0
    lines = (out / "shots.csv").read_text().splitlines()
    (out / "shots.csv").write_text("\n".join([lines[0], lines[1].replace(",40,", ",x,", 1)]))
    with pytest.raises(CampaignFormatError, match=r"shots.csv, line 2"):
        load_campaign(out)
    (out / "shots.csv").write_text("config,site\n")
    with pytest.raises(CampaignFormatError, match="missing columns"):
        load_campaign(out)


def test_stall_repeats_and_faults_round_trip_and_count(tmp_path):
    from retherm.campaign.figures import no_figures
    from retherm.campaign.shot import CampaignShot
    from retherm.campaign.store import Campaign, write_campaign

    site = sites.Site("s1", 20.0, 0.55)
    shots = run_sim(PAPER.read_text(), "p", [(0, site, 40.0, 1)], 0.5, 50.0, 20.0, workers=1)
    shots[0].attempts, shots[0].stall_faults = 3, ["no OA sample for 2.9 ms (limit 2.000 ms)", "step 6 ms late"]
    faulted = CampaignShot(
        "p",
        0,
        site,
        45.0,
        20.0,
        1,
        "FAULT",
        "over_temperature",
        "T 71 degC > 70 degC",
        "pid",
        no_figures(),
        trace={k: v[:10] for k, v in shots[0].trace.items()},
    )
    camp = Campaign({"configs": [{"label": "p"}]}, [shots[0], faulted])
    write_campaign(tmp_path, camp)
    back = load_campaign(tmp_path)
    assert back.shots[0].attempts == 3 and back.shots[0].stall_faults == shots[0].stall_faults
    assert back.shots[1].fault == "over_temperature" and back.shots[1].reason == faulted.reason
    assert np.array_equal(back.shots[1].trace["power_mw"], faulted.trace["power_mw"])
    st = stats.config_stats(back.shots, 120.0)
    assert (st.shots, st.done, st.faults, st.stall_repeats) == (2, 1, {"over_temperature": 1}, 2)


def test_a_campaign_keeps_its_configs_and_refuses_broken_traces(tmp_path):
    out = tmp_path / "c"
    assert (
        cli.main(
            [
                "--sim",
                "--sites",
                "1",
                "--aims",
                "40",
                "--out",
                str(out),
                "--no-progress",
                "--no-report",
                "--config",
                str(PAPER),
            ]
        )
        == 0
    )
    meta = json.loads((out / "campaign.json").read_text())
    copy = out / meta["configs"][0]["copy"]
    assert copy.read_bytes() == PAPER.read_bytes()  # the config as run, its sha256 recorded
    (out / "traces" / "paper_pid.npz").write_bytes(b"not a zip")
    with pytest.raises(CampaignFormatError, match=r"paper_pid.npz: cannot read the traces"):
        load_campaign(out)
    assert len(load_campaign(out, traces=False).shots) == 1
    (out / "campaign.json").write_text("{}")
    with pytest.raises(CampaignFormatError, match="campaign.json: needs a list 'configs'"):
        load_campaign(out)


def test_a_campaign_that_fails_mid_run_writes_every_shot_simulated_and_says_so(tmp_path, capsys):
    out = tmp_path / "c"
    args, plan, argv = campaign_plan_with_a_bad_site(
        ["--sim", "--out", str(out), "--config", str(PAPER), "--config", str(MODEL_BASED)]
    )
    assert cli.run_plan(args, plan, argv) == 3
    assert "campaign: paper_pid: the simulated shot at site bad at 40 degC failed" in capsys.readouterr().err
    camp = load_campaign(out)
    assert [(s.config, s.site.name) for s in camp.shots] == [("paper_pid", "band001"), ("paper_pid", "band002")]
    assert all(s.outcome == "DONE" and len(s.trace["t_ms"]) == 203 for s in camp.shots)
    meta = json.loads((out / "campaign.json").read_text())
    assert (meta["status"], meta["shots"], meta["shots_planned"]) == ("failed", 2, 6)
    assert "site.tau_ms = 20000 is invalid" in meta["error"]
    assert meta["stats"][0]["shots"] == 2


def test_a_complete_campaign_says_so(tmp_path):
    out = tmp_path / "c"
    assert cli.main(["--sim", "--sites", "1", "--aims", "40", "--out", str(out), "--no-progress", "--no-report"]) == 0
    meta = json.loads((out / "campaign.json").read_text())
    assert (meta["status"], meta["error"], meta["shots"], meta["shots_planned"]) == ("complete", None, 2, 2)


def pool_jobs(bad_at: int | None = None) -> list:
    band = sites.paper_band_sites(250, seed=6)
    if bad_at is not None:
        band[bad_at] = sites.Site("bad", 0.01, 0.5)
    return [(i, s, 40.0, 1 + i) for i, s in enumerate(band)]  # 250 shots: the pool path, 5 chunks of 50


def test_a_shot_failing_in_a_worker_keeps_every_shot_the_workers_simulated(tmp_path):
    got = []
    with pytest.raises(CampaignError, match="mb: the simulated shot at site bad at 40 degC failed"):
        run_sim(MODEL_BASED.read_text(), "mb", pool_jobs(bad_at=120), 0.5, 50.0, 20.0, workers=2, into=got)
    seeds = sorted(s.seed for s in got)
    assert len(seeds) == len(set(seeds))
    # the chunks before, the 20 shots of the failing chunk before its bad site, and the later chunks a worker
    # had started (they finish as the pool shuts down): whole, never the bad site
    assert set(range(1, 121)) <= set(seeds) and 121 not in seeds
    later = set(seeds) - set(range(1, 121))
    assert later in [set(range(151, 151 + 50 * n)) for n in range(3)], sorted(later)


class Interrupt:
    """A progress callback that is a Ctrl-C after `after` calls (as the user's, between two chunks)."""

    def __init__(self, after: int):
        self.left = after

    def __call__(self, n: int) -> None:
        self.left -= 1
        if self.left == 0:
            raise KeyboardInterrupt


@pytest.mark.parametrize("workers", [1, 2])
def test_an_interrupted_run_keeps_every_shot_simulated(workers):
    got = []
    with pytest.raises(KeyboardInterrupt):
        run_sim(MODEL_BASED.read_text(), "mb", pool_jobs(), 0.5, 50.0, 20.0, workers, Interrupt(3), into=got)
    seeds = sorted(s.seed for s in got)
    if workers == 1:
        assert seeds == list(range(1, 16))  # 3 chunks of 250 // 50 = 5 shots
    else:  # 3 chunks of 50 taken, and those the workers were running when it came
        assert seeds == list(range(1, len(seeds) + 1)) and len(seeds) in (150, 200, 250)


def test_ctrl_c_writes_the_shots_treated_so_far_and_records_the_interruption(tmp_path):
    out = tmp_path / "c"
    argv = ["--sim", "--sites", "2000", "--aims", "30,40,50", "--workers", "1", "--out", str(out), "--no-report"]
    p = subprocess.Popen(
        [sys.executable, str(REPO / "tools" / "campaign.py"), *argv, "--config", str(PAPER)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    seen = b""
    try:  # the progress bar on stderr: Ctrl-C once shots are done
        while not re.search(rb" ([1-9]\d*)/6000 ", seen):
            chunk = p.stderr.read1(4096)
            assert chunk, seen.decode(errors="replace")
            seen += chunk
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 130, (seen + stderr).decode(errors="replace")
    assert b"interrupted (SIGINT); writing the" in stderr and b"Traceback" not in stderr
    meta = json.loads((out / "campaign.json").read_text())
    camp = load_campaign(out)
    assert meta["status"] == "interrupted" and meta["shots_planned"] == 6000
    assert 0 < len(camp.shots) == meta["shots"] < 6000 and all(s.outcome == "DONE" for s in camp.shots)
    assert b"campaign stopped (interrupted) after" in stdout


def test_a_campaign_in_simulation_has_the_loops_dead_time(tmp_path):
    """--actuation-delay-us: the simulation's bridge applies each command that much later (the PID then
    rises later and overshoots more), and campaign.json says so."""
    out = {}
    for d in (0, 400):
        path = tmp_path / f"d{d}"
        argv = ["--sim", "--sites", "3", "--aims", "30", "--actuation-delay-us", str(d), "--workers", "1"]
        assert (
            cli.main([*argv, "--config", "config/paper_pid.toml", "--out", str(path), "--no-progress", "--no-report"])
            == 0
        )
        meta = json.loads((path / "campaign.json").read_text())
        assert meta["actuation_delay_us"] == d and meta["actuation_jitter_us"] == 0.0
        out[d] = load_campaign(path).shots
    for a, b in zip(out[0], out[400]):
        assert a.site == b.site
        assert b.true_figures.overshoot_pct > a.true_figures.overshoot_pct
        assert not np.array_equal(a.trace["power_mw"], b.trace["power_mw"])


def test_dose_guided_campaign_records_the_measured_and_true_dose_and_reads_back(tmp_path, capsys):
    """--dose: every shot ends at the dose (dose_reached) within half a step's increment of it (the engine's
    record), its true dose from the site's true temperature by the engine's own rule; fixed-time shots record
    their dose too; shots.csv keeps all four columns, and a campaign written without them reads back (NaN)."""
    argv = ["--sim", "--sites", "4", "--aims", "55", "--workers", "1", "--no-progress", "--no-report"]
    fixed, guided = tmp_path / "fixed", tmp_path / "guided"
    assert cli.main([*argv, "--out", str(fixed)]) == 0
    assert cli.main([*argv, "--dose", "1.0", "--out", str(guided)]) == 0
    assert "Thermal dose Omega at laser-off" in capsys.readouterr().out
    for s in load_campaign(fixed).shots:
        assert s.outcome == "DONE" and s.dose > 0 and s.true_dose > 0 and s.dose_target == 0 and not s.dose_reached
    shots = load_campaign(guided).shots
    assert json.loads((guided / "campaign.json").read_text())["dose_target"] == 1.0
    assert len(shots) == 8
    for s in shots:
        assert s.outcome == "DONE" and s.dose_reached and s.dose_target == 1.0, (s.config, s.site.name, s.reason)
        step = _core.ArrheniusRatePerS(_core.DoseConfig(), s.figures.peak_temperature_c) * 1e-3  # at most, a step
        assert abs(s.dose - 1.0) <= 0.5 * step + 1e-6 and 0.5 < s.true_dose / s.dose < 2.0, (s.dose, s.true_dose)
        assert 0.0 < s.t_dose_ms < 1000.0, s.t_dose_ms  # ms from loop start, within the irradiation cap
    rows = {r["config"]: r for r in stats.dose_rows(shots)}
    assert rows["model_based"]["which"] == "true" and rows["model_based"]["n"] == 4
    assert rows["model_based"]["target"] == 1.0 and 0.0 <= rows["model_based"]["within_goal_pct"] <= 100.0
    t_dose = [s.t_dose_ms for s in shots if s.config == "model_based"]
    assert rows["model_based"]["t_dose_median_ms"] == pytest.approx(float(np.median(t_dose)))
    # the report's dose table and figure: one row per config, the true dose judged
    md, _ = write_report(guided)
    text = md.read_text()
    assert "### The thermal dose at laser-off" in text and "fig_dose.png" in text
    dose_rows_md = [line for line in text.splitlines() if line.startswith("| model_based | 55.0 | 4 | true |")]
    assert len(dose_rows_md) == 1 and "(4 reached)" in dose_rows_md[0], dose_rows_md
    assert (guided / "figures" / "fig_dose.png").stat().st_size > 10_000
    # an older campaign without the dose columns
    csv_path = guided / "shots.csv"
    with open(csv_path, newline="") as f:
        rows_in = list(csv.reader(f))
    dose_columns = ("dose", "true_dose", "dose_target", "dose_reached", "t_dose_ms")
    keep = [i for i, c in enumerate(rows_in[0]) if c not in dose_columns]
    with open(csv_path, "w", newline="") as f:
        csv.writer(f).writerows([[row[i] for i in keep] for row in rows_in])
    old = load_campaign(guided).shots
    assert math.isnan(old[0].dose) and old[0].dose_target == 0.0 and not old[0].dose_reached
    assert math.isnan(old[0].t_dose_ms)
    md, _ = write_report(guided)  # no dose known: no dose section, and the stale figure removed
    assert "thermal dose at laser-off" not in md.read_text() and not (guided / "figures" / "fig_dose.png").exists()
