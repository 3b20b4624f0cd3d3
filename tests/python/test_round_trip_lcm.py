"""The loop the paper describes, closed on the engine's own logs:
campaign over LCM -> lcm-logger log -> identify.py --lcm-log -> synth.py -> config -> campaign."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from conftest import write_test_config
from retherm.campaign import cli
from retherm.campaign.lcm_runner import log_files
from retherm.campaign.provenance import sha256_file
from retherm.campaign.store import load_campaign
from retherm.processes import REPO
from witnessed import measure

pytestmark = pytest.mark.lcm


def run(tool, *argv):
    r = subprocess.run(
        [sys.executable, str(REPO / "tools" / tool), *map(str, argv)], capture_output=True, text=True, cwd=REPO
    )
    return r


def test_campaign_log_identify_synth_campaign(build_dir, lcm_url, tmp_path, witness):
    # the tests' 20 ms OA timeout and 50 ms step gap (host stalls; see conftest), as the base of everything
    base = write_test_config(tmp_path / "base.toml")

    def campaign_and_identify(i):
        first = tmp_path / f"first{i}"
        t0 = time.monotonic()
        rc = cli.main(
            [
                "--sites",
                "2",
                "--aims",
                "35,42,50",
                "--noise-c",
                "0.3",
                "--seed",
                "11",
                "--config",
                str(base),
                "--lcm-url",
                lcm_url,
                "--out",
                str(first),
                "--no-progress",
                "--no-report",
            ]
        )
        t1 = time.monotonic()
        models = tmp_path / f"models{i}.json"
        logs = log_files(first, "base")  # one lcm-logger file per site (the configs are interleaved site by site)
        r = run("identify.py", "--lcm-log", *logs, "--out", models, "--select", "bj", "--no-progress")
        return first, rc, logs, r, models, (t0, t1)

    def safety(a):
        _, rc, logs, r, models, _ = a
        assert rc == 0 and len(logs) == 2, (rc, logs)
        assert r.returncode in (0, 2), r.stdout + r.stderr  # 2: no usable data set, judged below

    def enough_clean_shots(a):
        # 6 shots; a shot a host stall slipped is skipped (sysid.lcmlog: a late step or sample, or the probe's
        # samples stopped), a model may be flagged, and the synthesis needs the correlation of at least 3
        # unflagged models (4 shots left too little margin): a figure of the host's timing, the campaign run
        # again only after a stall the witness saw during it
        assert a[3].returncode == 0, a[3].stdout + a[3].stderr  # every shot skipped as stalled: exit 2
        doc = json.loads(a[4].read_text())
        sets = [s for s in doc["datasets"] if s.get("models")]
        assert len(sets) >= 4, a[3].stdout
        return a, doc, sets

    a, doc, sets = measure(witness, campaign_and_identify, enough_clean_shots, safety, window=lambda a: a[5])
    first, models = a[0], a[4]
    truth = {s["name"]: s for s in json.loads((first / "campaign.json").read_text())["sites"]}
    assert doc["correlation"]["slope_per_s"] is not None, doc["correlation"]
    # each data set is a shot of a known site: BJ on the closed-loop shot recovers it (docs/sysid.md: median
    # errors ~1 % at 0.5 degC; the OA scale calibrated from 9 noisy pulses spreads kappa by a few %)
    camp = load_campaign(first, traces=False)
    by_id = {}
    for s in sets:
        bj = s["models"]["bj"]
        by_id[s["name"]] = (bj["tau_ms"], bj["kappa"])  # <site>.lcmlog:shot<id>: each engine counts from 1
    assert len(by_id) == len(sets)
    taus = sorted(t["tau_ms"] for t in truth.values())
    for tau, kappa in by_id.values():
        site = min(truth.values(), key=lambda t: abs(t["tau_ms"] - tau))
        assert tau == pytest.approx(site["tau_ms"], rel=0.08), (tau, kappa, taus)
        assert kappa == pytest.approx(site["kappa_c_per_mw"], rel=0.10), (tau, kappa, site)
    assert all(s.outcome == "DONE" for s in camp.shots)

    ctrl = tmp_path / "controller.toml"
    r = run("synth.py", "--models", models, "--base", base, "--out", ctrl, "--quiet", "--starts", "2")
    assert r.returncode == 0, r.stdout + r.stderr
    assert sha256_file(models) in ctrl.read_text()  # the config says which identification it was made from

    second = tmp_path / "second"
    assert (
        cli.main(
            [
                "--models",
                str(models),
                "--sites",
                "2",
                "--aims",
                "40",
                "--noise-c",
                "0.3",
                "--config",
                str(ctrl),
                "--lcm-url",
                lcm_url,
                "--out",
                str(second),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )
    meta = json.loads((second / "campaign.json").read_text())
    assert meta["configs"][0]["sha256"] == sha256_file(ctrl) and meta["models_sha256"] == sha256_file(models)
    again = load_campaign(second, traces=False)
    assert len(again.shots) == 2 and all(s.outcome == "DONE" for s in again.shots)
    # the sites of the second campaign are the identified ones (shots.csv keeps 9 significant digits, so
    # compare to that precision: rounding both to 6 decimals differed when the 7th was near a half)
    identified = [t for t, _ in by_id.values()]
    assert all(any(abs(s.site.tau_ms - t) <= 1e-8 * t for t in identified) for s in again.shots)
