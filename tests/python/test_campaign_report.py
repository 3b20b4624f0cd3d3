"""report.md / report.html of a campaign: from a --sim campaign, from hand-made LCM-like data, bad input.

No processes: the --sim campaign runs through the bindings, the LCM-like one is
built by hand (traces of a first-order site under a saturating controller).
"""

from __future__ import annotations

import base64
import html
import json
import re
import runpy
import shutil
from pathlib import Path

import numpy as np
import pytest
from retherm import paper
from retherm.aom_command_t import aom_command_t
from retherm.campaign import cli, report, stats
from retherm.campaign.figures import no_figures, shot_figures
from retherm.campaign.provenance import sha256_file
from retherm.campaign.shot import CampaignShot
from retherm.campaign.sites import Site
from retherm.campaign.store import SHOT_COLUMNS, Campaign, CampaignFormatError, load_campaign, write_campaign

REPO = Path(__file__).resolve().parents[2]
CAL, CTL, DONE, FAULT = (
    aom_command_t.STATE_CALIBRATING,
    aom_command_t.STATE_CONTROLLING,
    aom_command_t.STATE_DONE,
    aom_command_t.STATE_FAULT,
)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "campaign"
    rc = cli.main(["--sim", "--sites", "3", "--aims", "30,50", "--out", str(out), "--no-progress"])
    assert rc == 0
    return out


def _limits(camp: Campaign) -> dict[str, float]:
    return {c["label"]: c["power_max_mw"] for c in camp.meta["configs"]}


def _assert_self_contained(page: str) -> None:
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)
    assert "<script" not in page.lower() and "<link" not in page.lower() and "@import" not in page
    imgs = re.findall(r"""<img[^>]*\ssrc="([^"]*)\"""", page)
    assert imgs, "the report has figures"
    for src in imgs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"


def _assert_table2(camp: Campaign, md: str, page: str) -> None:
    """Table 2 of every config, over all aims and per aim, as stats.config_stats computes it, and the paper's."""
    limits = _limits(camp)
    for label in camp.configs():
        shots = camp.of(label)
        st = stats.config_stats(shots, limits[label])
        for k in stats.TABLE2_METRICS:
            assert st.table2[k].n > 0
            assert str(st.table2[k]) in md and str(st.table2[k]) in page
        for aim in {s.aim_c for s in shots}:
            per_aim = stats.config_stats([s for s in shots if s.aim_c == aim], limits[label])
            row = " | ".join(
                [
                    label,
                    f"{aim:g}",
                    f"{per_aim.done}/{per_aim.shots}",
                    *(str(per_aim.table2[k]) for k in stats.TABLE2_METRICS),
                ]
            )
            assert row in md
        assert f"{st.worst['t99_ms'].value:.1f}" in md
    for mean, std in paper.TABLE2.values():  # the paper's own figures
        assert f"{mean:.2f} +- {std:.2f}" in md and f"{mean:.2f} +- {std:.2f}" in page


def test_sim_campaign_writes_both_reports_with_the_campaigns_own_figures(sim_dir):
    md_path, html_path = sim_dir / "report.md", sim_dir / "report.html"
    md, page = md_path.read_text(), html_path.read_text()
    camp = load_campaign(sim_dir)
    _assert_self_contained(page)
    _assert_table2(camp, md, page)
    # the md references the PNGs in figures/, which exist
    refs = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", md)
    assert {"figures/fig_representative.png", "figures/fig_t99_bound.png", "figures/fig_box.png"} <= set(refs)
    assert all((sim_dir / r).is_file() for r in refs)
    assert len(re.findall(r"<img ", page)) == len(refs)
    # how to rerun: the command, the configs' sha256, the git revision
    assert html.escape(camp.meta["command"], quote=False) in page and camp.meta["command"] in md
    for c in camp.meta["configs"]:
        assert c["sha256"] in page and c["sha256"] in md
    if camp.meta["git"]:
        assert camp.meta["git"] in page
    # the order of the sections
    heads = [
        md.index(h)
        for h in (
            "## 1. How to rerun",
            "## 2. Table 1",
            "## 3. The controllers",
            "## 4. Table 2",
            "## 5. Figures",
            "## 6. Identification from",
            "## 7. Notes",
        )
    ]
    assert heads == sorted(heads)
    # no identification: Table 1 of the treated sites, said so
    assert "No identification was given" in md
    taus = [s["tau_ms"] for s in camp.meta["sites"]]
    assert f"[{min(taus):.2f}, {max(taus):.2f}]" in md
    # the paper's PID has no [provenance]: gamma computed over the paper's band (5.258, the synthesis' figure)
    assert "computed for this report" in md and "| gamma (worst case over the band) | 5.258 |" in md
    # --sim: the true-temperature Table 2
    assert "Table 2 of the true site temperature" in md


def test_report_cli_rebuilds_and_rejects_bad_input(sim_dir, tmp_path, capsys):
    d = tmp_path / "copy"
    shutil.copytree(sim_dir, d)
    (d / "report.html").unlink()
    assert report.main([str(d)]) == 0
    assert (d / "report.html").is_file()
    assert report.main([str(tmp_path / "nowhere")]) == 2
    assert "nowhere" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        report.main(["--help"])
    assert exc.value.code == 0
    ns = runpy.run_path(str(REPO / "tools" / "report.py"), run_name="not_main")
    assert ns["main"] is report.main


@pytest.mark.parametrize("damage", ["bad number", "missing column"])
def test_a_broken_shots_csv_is_a_clear_error_naming_the_file(sim_dir, tmp_path, damage, capsys):
    d = tmp_path / "broken"
    shutil.copytree(sim_dir, d)
    lines = (d / "shots.csv").read_text().splitlines()
    if damage == "bad number":
        cells = lines[2].split(",")
        cells[3] = "not-a-number"  # tau_ms of the second shot
        lines[2] = ",".join(cells)
    else:
        lines[0] = lines[0].replace("tau_ms,", "tau,", 1)
    (d / "shots.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(CampaignFormatError, match=r"shots\.csv") as exc:
        report.write_report(d)
    assert str(d / "shots.csv") in str(exc.value)
    if damage == "bad number":
        assert "line 3" in str(exc.value)
    assert report.main([str(d)]) == 2
    assert "shots.csv" in capsys.readouterr().err


# -- a campaign over LCM, by hand ----------------------------------------------------------------


def _shot_trace(site: Site, aim: float, start: float, limit: float, seed: int, fault_at: int | None = None):
    """A 1 kHz trace like shot_result_t: 2 calibration steps, the loop (a saturating P + feedforward law on the
    first-order site, noisy measurement), a DONE step; or cut short by a FAULT step at `fault_at`."""
    rng = np.random.default_rng(seed)
    n = 200 if fault_at is None else fault_at
    true_t, meas, power = [], [], []
    temp = start
    for _ in range(n):
        y = temp + rng.normal(0.0, 0.2)
        p = float(np.clip((aim - start) / site.kappa_c_per_mw + 8.0 * (aim - y), 0.0, limit))
        true_t.append(temp)
        meas.append(y)
        power.append(p)
        temp += (-(temp - start) + site.kappa_c_per_mw * p) / site.tau_ms
    end = DONE if fault_at is None else FAULT
    trace = {
        "t_ms": np.arange(-2, n + 1, dtype=np.float32),
        "temperature_c": np.array([np.nan, np.nan, *meas, meas[-1]], dtype=np.float32),
        "power_mw": np.array([0.0, 0.0, *power, 0.0], dtype=np.float32),
        "state": np.array([CAL, CAL, *([CTL] * n), end], dtype=np.int8),
    }
    return trace


STALLS = ["no OA sample for 2.41 ms", "control steps 6.2 ms apart"]


def _hand_made_campaign(d: Path) -> Campaign:
    configs = [REPO / "config" / "controller.toml", REPO / "config" / "model_based.toml"]
    sites = [Site("hand001", 22.0, 0.84), Site("hand002", 60.0, 1.40)]
    aims, start, limit = [30.0, 45.0], 20.0, 120.0
    meta = {
        "command": "python tools/campaign.py --sites 2 --aims 30,45 --config config/controller.toml"
        " --config config/model_based.toml --out /tmp/hand",
        "date": "2026-01-01T00:00:00+00:00",
        "mode": "lcm",
        "lcm_url": "udpm://239.255.76.69:7667?ttl=0",
        "seed": 7,
        "aims_c": aims,
        "noise_c": 0.2,
        "duration_ms": 200.0,
        "start_c": start,
        "site_source": "paper band",
        "models": None,
        "sites": [s.__dict__ for s in sites],
        "configs": [
            {
                "label": p.stem,
                "path": str(p),
                "sha256": sha256_file(p),
                "controller": "ModelBased" if "model" in p.stem else "Pid",
                "power_max_mw": limit,
            }
            for p in configs
        ],
        "versions": {"retherm": "0.1.0"},
        "git": "abc1234",
        "machine": {"host": "test", "cpus": 2},
        "engine": {
            p.stem: {
                "cycles": 1234,
                "latency_p50_us": 14.0,
                "latency_p99_us": 87.5,
                "latency_max_us": 1769.4,
                "missed_periods": 3,
                "host_stalls": 5,
                "host_stalls_over_1ms": 2,
                "dead_time_mean_us": 212.4,
                "dead_time_p99_us": 455.0,
                "realtime": True,
                "oa_samples": 3702,
                "oa_lost": 0,
                "log": f"/tmp/hand/lcm/{p.stem}.lcmlog",
            }
            for p in configs
        },
        "wall_s": 9.5,
    }
    camp = Campaign(meta)
    seed = 0
    for p in configs:
        for i, site in enumerate(sites):
            for aim in aims:
                seed += 1
                faulted = p.stem == "model_based" and i == 1 and aim == 45.0
                tr = _shot_trace(site, aim, start, limit, seed, fault_at=60 if faulted else None)
                fig = (
                    shot_figures(
                        tr["t_ms"],
                        tr["temperature_c"],
                        tr["power_mw"],
                        tr["state"],
                        aim,
                        start,
                        site.tau_ms,
                        site.kappa_c_per_mw,
                        limit,
                    )
                    if not faulted
                    else no_figures()
                )
                camp.shots.append(
                    CampaignShot(
                        config=p.stem,
                        site_index=i,
                        site=site,
                        aim_c=aim,
                        start_c=start,
                        seed=seed,
                        outcome="FAULT" if faulted else "DONE",
                        fault="temperature_high" if faulted else "none",
                        reason="measured 71.2 degC above the 70 degC limit" if faulted else "",
                        controller="model_based" if "model" in p.stem else "pid",
                        figures=fig,
                        attempts=3 if (i, aim) == (0, 30.0) else 1,
                        trace=tr,
                        stall_faults=STALLS if (i, aim) == (0, 30.0) else [],
                    )
                )
    write_campaign(d, camp)
    (d / "lcm").mkdir()
    for p in configs:
        (d / "lcm" / f"{p.stem}.lcmlog").write_bytes(b"")
    return camp


@pytest.mark.parametrize(
    ("key", "value", "named"),
    [
        ("machine", "abc", "machine = 'abc' must be a JSON dict"),
        ("versions", [1], "versions = [1] must be a JSON dict"),
        ("engine", "abc", "engine = 'abc' must be a JSON dict"),
        ("noise_c", True, "noise_c = True must be a number"),
        ("configs.power_max_mw", "abc", "configs[0].power_max_mw = 'abc' must be a number"),
    ],
)
def test_a_campaign_json_of_wrong_types_is_refused_naming_the_key(sim_dir, tmp_path, key, value, named, capsys):
    d = tmp_path / "typed"
    shutil.copytree(sim_dir, d)
    meta = json.loads((d / "campaign.json").read_text())
    if key.startswith("configs."):
        meta["configs"][0][key.split(".")[1]] = value
    else:
        meta[key] = value
    (d / "campaign.json").write_text(json.dumps(meta))
    assert report.main([str(d)]) == 2
    err = capsys.readouterr().err
    assert named in err and "campaign.json" in err, err


def test_traces_of_the_wrong_shape_and_an_unwritable_report_are_named(sim_dir, tmp_path, capsys):
    d = tmp_path / "shape"
    shutil.copytree(sim_dir, d)
    npz = sorted((d / "traces").glob("*.npz"))[0]
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["power_mw"] = arrays["power_mw"][:, :-3]  # shorter than state
    np.savez_compressed(npz, **arrays)
    assert report.main([str(d)]) == 2
    assert "power_mw" in capsys.readouterr().err
    w = tmp_path / "unwritable"
    shutil.copytree(sim_dir, w)
    (w / "report.md").unlink()
    (w / "report.md").mkdir()  # a directory where the report goes
    assert report.main([str(w)]) == 2
    assert "cannot write the report" in capsys.readouterr().err
    assert not [p.name for p in w.iterdir() if p.name.endswith(".tmp")]


def test_report_of_hand_made_lcm_data(tmp_path):
    d = tmp_path / "hand"
    _hand_made_campaign(d)
    md_path, html_path = report.write_report(d)
    md, page = md_path.read_text(), html_path.read_text()
    _assert_self_contained(page)
    camp = load_campaign(d)
    _assert_table2(camp, md, page)
    # the fault with its reason, the host-stall repeats, the engine's loop summary
    assert "measured 71.2 degC above the 70 degC limit" in page and "temperature_high" in md
    assert "Shots repeated after host stalls" in md and "| controller | hand001 | 30 | 3 | DONE |" in md
    if "stall_reasons" in SHOT_COLUMNS:  # the store keeps the reasons of the repeated attempts
        assert "; ".join(STALLS) in md
    else:
        assert "not the reasons of the repeated ones" in md
    assert "| controller | 1234 | 14.0 | 87.5 | 1769.4 | 3 | 5 (2) | 212 / 455 | yes | 3702 | 0 |" in md
    # gamma and margins from controller.toml's [provenance], not computed
    assert "| gamma (worst case over the band) | 4.2111 |" in md and "computed for this report" not in md
    assert "not defined for the model-based law" in md
    # no true temperature over LCM; the limit is never exceeded
    assert "true site temperature" not in md
    assert all(stats.config_stats(camp.of(lab), 120.0).above_limit == 0 for lab in camp.configs())
    # the LCM logs are named relative to the campaign
    assert "lcm/<config>/<site>.lcmlog" in md


def _models_file(path: Path) -> Path:
    rng = np.random.default_rng(3)
    tau = rng.uniform(8.0, 70.0, 40)
    kappa = 17.33 * tau * 1e-3 + 0.36 + rng.uniform(-0.15, 0.15, tau.size)
    sets = [
        {
            "name": f"site_{i:04d}.csv",
            "chosen": "bj",
            "models": {"bj": {"tau_ms": t, "kappa": k, "bfr": 90.0 + i * 0.1, "flags": [] if i else ["tau_poor"]}},
        }
        for i, (t, k) in enumerate(zip(tau, kappa))
    ]
    ok = slice(1, None)

    def st(x):
        return {"min": float(x.min()), "max": float(x.max()), "mean": float(x.mean()), "std": float(x.std(ddof=1))}

    doc = {
        "select": "bj",
        "datasets": sets,
        "failed": {},
        "summary": {
            "n": 39,
            "n_flagged": 1,
            "n_excluded": 1,
            "bfr": st(90.0 + np.arange(1, 40) * 0.1),
            "tau_ms": st(tau[ok]),
            "kappa": st(kappa[ok]),
        },
        "correlation": {"method": "york", "slope_per_s": 17.21, "intercept": 0.3654, "band": 0.161, "n": 39},
    }
    path.write_text(json.dumps(doc))
    return path


def test_table1_and_figures_of_a_models_file_and_a_bad_one(tmp_path, capsys):
    d = tmp_path / "hand"
    _hand_made_campaign(d)
    models = _models_file(tmp_path / "models.json")
    _, html_path = report.write_report(d, models=models)
    md, page = (d / "report.md").read_text(), html_path.read_text()
    doc = json.loads(models.read_text())
    s = doc["summary"]["tau_ms"]
    assert f"[{s['min']:.2f}, {s['max']:.2f}]" in md and f"{s['mean']:.2f} +- {s['std']:.2f}" in page
    assert "| identified (york) | 17.21 | 0.365 | 0.161 | 39 |" in md
    assert "23.94 +- 13.81" in md  # the paper's Table 1
    assert sha256_file(models) in md
    assert (d / "figures" / "fig_correlation.png").is_file() and "figures/fig_correlation.png" in md
    _assert_self_contained(page)
    # rebuilt without the models file: Table 1 of the sites, the identification's figures gone
    report.write_report(d)
    assert "No identification was given" in (d / "report.md").read_text()
    assert not (d / "figures" / "fig_correlation.png").exists()
    bad = tmp_path / "bad.json"
    bad.write_text('{"datasets": 3}')
    with pytest.raises(report.ReportInputError, match=re.escape(str(bad))):
        report.write_report(d, models=bad)
    assert report.main([str(d), "--models", str(tmp_path / "absent.json")]) == 2
    assert "absent.json" in capsys.readouterr().err


def test_report_of_a_partial_campaign(tmp_path):
    """A campaign interrupted before its second config, or before any shot: the report says so."""
    d = tmp_path / "hand"
    camp = _hand_made_campaign(d)
    camp.shots = [s for s in camp.shots if s.config == "controller"]
    shutil.rmtree(d)
    write_campaign(d, camp)
    md = report.write_report(d)[0].read_text()
    assert "No shots of model_based" in md
    # stopped before any shot: still a report, that says so
    camp.shots = []
    shutil.rmtree(d)
    write_campaign(d, camp)
    md = report.write_report(d)[0].read_text()
    assert md.startswith("# Treatment campaign") and "The campaign has no shots" in md and "## 7. Notes" in md
