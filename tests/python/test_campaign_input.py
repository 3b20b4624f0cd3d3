"""Bad input to tools/campaign.py: refused before anything runs, exit 2, one line naming what is wrong and where."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from retherm.campaign import cli, sites
from retherm.processes import REPO

PAPER = REPO / "config" / "paper_pid.toml"


def campaign(tmp_path, *argv: str) -> int:
    """tools/campaign.py --sim on one aim into tmp_path/out; its exit status."""
    out = ["--out", str(tmp_path / "out")] if "--out" not in argv else []
    return cli.main(["--sim", "--aims", "40", "--config", str(PAPER), "--no-progress", "--no-report", *out, *argv])


def refused(tmp_path, capsys, *argv: str) -> str:
    """The one-line message of a campaign refused with exit 2; nothing written."""
    assert campaign(tmp_path, *argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("campaign: ") and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()
    return err


def models_file(tmp_path, datasets) -> str:
    path = tmp_path / "models.json"
    path.write_text(json.dumps({"datasets": datasets}))
    return str(path)


def bj(**model) -> dict:
    return {"name": "a.csv", "models": {"bj": {"flags": [], **model}}}


@pytest.mark.parametrize(
    "content, message",
    [
        # a truncated last row (no kappa), and a row of more fields than the header
        ("name,tau_ms,kappa\nsite_a,20,0.5\nsite_b,24.9", "truth.csv, line 3 (site 'site_b'): kappa has no value"),
        ("name,tau_ms,kappa\nsite_a,20,0.5,7\n", "truth.csv, line 2: more fields than the header's 3"),
        ("name,tau_ms,kappa\nsite_a,abc,0.5\n", "line 2 (site 'site_a'): tau_ms 'abc' is not a number"),
        # the plant's own ranges (ThermalSiteParams::Validate), not retyped
        ("name,tau_ms,kappa\ngood,20,0.5\nbad,20000,0.5\n", "line 3 (site 'bad'): tau_ms out of the plant's range"),
        ("name,tau_ms,kappa\nbad,20,0\n", "kappa out of the plant's range (site.kappa_c_per_mw = 0 is invalid"),
        ("name,tau_ms,kappa\na,20,0.5\nb,nan,0.5\n", "truth.csv, line 3 (site 'b'): tau_ms out of the plant's"),
        ("name,tau\na,20\n", "truth.csv: a truth file needs the columns tau_ms and kappa"),
        ("name,tau_ms,kappa\n", "truth.csv: a truth file with no rows of sites"),
        ("name,tau_ms,kappa\n" + "x" * 140_000 + ",20,0.5\n", "truth.csv, line 2: not CSV (field larger"),
    ],
)
def test_a_bad_truth_file_is_named_with_its_line_and_field(tmp_path, capsys, content, message):
    truth = tmp_path / "truth.csv"
    truth.write_text(content)
    err = refused(tmp_path, capsys, "--truth", str(truth))
    assert message in err
    assert err.count("line") <= 1  # the file and line once, not repeated


def test_the_range_comes_from_the_plant(tmp_path, capsys):
    truth = tmp_path / "truth.csv"
    truth.write_text("name,tau_ms,kappa\nedge,10000,100\n")  # the plant's limits, inclusive: accepted
    assert [s.tau_ms for s in sites.truth_sites(truth)] == [10000.0]
    truth.write_text("name,tau_ms,kappa\nedge,10000.5,100\n")
    assert "site.tau_ms = 10000.5 is invalid: must be in [0.1, 10000]" in refused(
        tmp_path, capsys, "--truth", str(truth)
    )


@pytest.mark.parametrize(
    "datasets, message",
    [
        ([bj(kappa=0.5)], "models.json, datasets[0], models.bj (site 'a'): tau_ms has no value"),
        ([bj(tau_ms="abc", kappa=0.5)], "datasets[0], models.bj (site 'a'): tau_ms 'abc' is not a number"),
        ([bj(tau_ms=None, kappa=0.5)], "tau_ms has no value"),
        ([bj(tau_ms=True, kappa=0.5)], "tau_ms True is not a number"),
        ([bj(tau_ms=20.0, kappa=0.5), bj(tau_ms=20.0, kappa=500.0)], "datasets[1], models.bj (site 'a'): kappa out"),
        ([1, 2], "models.json, datasets[0]: a data set must be an object"),
        ([{"name": "a", "models": [1]}], "datasets[0]: 'models' must be an object"),
        ([{"name": "a", "models": {"bj": [1]}}], "datasets[0]: models.bj must be an object"),
        ({"a": 1}, "models.json: not a models file of tools/identify.py (needs a list 'datasets')"),
    ],
)
def test_a_bad_models_file_is_named_with_its_data_set_and_key(tmp_path, capsys, datasets, message):
    assert message in refused(tmp_path, capsys, "--models", models_file(tmp_path, datasets))


@pytest.mark.parametrize("option", ["--truth", "--models", "--config"])
def test_a_file_that_is_not_utf8_is_named(tmp_path, capsys, option):
    path = tmp_path / "latin1.txt"
    path.write_bytes(b"name,tau_ms,kappa\nsit\xe9,20,0.5\n")
    assert f"{path}: not UTF-8 text" in refused(tmp_path, capsys, option, str(path))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--noise-c", "nan"], "--noise-c nan: probe.noise_c = nan is invalid: must be a finite number"),
        (["--noise-c", "inf"], "--noise-c inf: probe.noise_c = inf is invalid"),
        (["--noise-c", "25"], "--noise-c 25.0: probe.noise_c = 25 is invalid: must be in [0, 20]"),
        (["--start-c", "nan"], "--start-c nan: site.start_temperature_c = nan is invalid"),
        (["--start-c", "-20"], "--start-c -20.0: site.start_temperature_c = -20 is invalid: must be in [-10, 60]"),
        (["--duration-ms", "nan"], "--duration-ms must be a finite number > 0, got nan"),
        (["--workers", "0"], "--workers must be >= 1, got 0"),
        (["--workers", "-2"], "--workers must be >= 1, got -2"),
        (["--seed", "-1"], "--seed must be in [0, 4294967295], got -1"),
        (["--attempts", "0"], "--attempts must be >= 1, got 0"),
        (["--actuation-delay-us", "nan"], "--actuation-delay-us must be a finite number in [0, 100000] us, got nan"),
        (["--actuation-delay-us", "-1"], "--actuation-delay-us must be a finite number in [0, 100000] us, got -1.0"),
        (["--actuation-jitter-us", "inf"], "--actuation-jitter-us must be a finite number in [0, 100000] us"),
    ],
)
def test_a_bad_option_is_named(tmp_path, capsys, argv, message):
    assert message in refused(tmp_path, capsys, "--sites", "1", *argv)


def test_out_is_never_a_file_nor_a_directory_of_other_files(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    assert f"--out {afile} exists and is not a directory" in refused(
        tmp_path, capsys, "--sites", "1", "--out", str(afile)
    )
    assert "cannot create --out" in refused(tmp_path, capsys, "--sites", "1", "--out", str(afile / "sub"))
    other = tmp_path / "other"
    other.mkdir()
    (other / "shots.csv").write_text("my data")
    (other / "report.md").write_text("my report")
    err = refused(tmp_path, capsys, "--sites", "1", "--out", str(other))
    assert f"--out {other} holds other files and no campaign.json" in err
    assert afile.read_text() == "keep me"
    assert (other / "shots.csv").read_text() == "my data" and (other / "report.md").read_text() == "my report"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert campaign(tmp_path, "--sites", "1", "--out", str(empty)) == 0  # a new or empty directory is fine
    assert (empty / "campaign.json").exists()


def test_the_tool_prints_one_line_and_no_traceback(tmp_path):
    truth = tmp_path / "truth.csv"
    truth.write_text("name,tau_ms,kappa\nsite_a,20,0.5\nsite_b,24.9")
    r = subprocess.run(
        [
            sys.executable,
            str(REPO / "tools" / "campaign.py"),
            "--sim",
            "--truth",
            str(truth),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and r.stderr == f"campaign: {truth}, line 3 (site 'site_b'): kappa has no value\n"
