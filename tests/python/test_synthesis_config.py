"""The written config loads through the engine's loader and round-trips the gains."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import retherm._core as core
from retherm.synthesis import PAPER_PID, UncertaintySet, worst_case
from retherm.synthesis.configio import load_base, read_pid, write_config
from retherm.synthesis.pid import Pid
from retherm.synthesis.verify import robust_stability

ROOT = Path(__file__).resolve().parents[2]


def test_written_config_loads_and_round_trips(tmp_path):
    base = load_base(ROOT / "config" / "paper_pid.toml")
    pid = Pid(1.7419123456789, 0.0135821234567, -0.000499931234567, integrator="backward_euler")
    pf = ([0.00840287, 0.00711903], [1.0, -1.77897, 0.794427])
    out = tmp_path / "c.toml"
    text = write_config(out, pid, pf, base, {"tool": "test", "gamma": 4.2, "tau_ms_range": [7.27, 77.65]}, "a header")
    assert text.startswith("# a header")
    cfg = core.LoadEngineConfigFile(str(out))
    got = read_pid(cfg)
    assert (got.kp_mw_per_c, got.ti_s, got.td_s) == (pid.kp_mw_per_c, pid.ti_s, pid.td_s)
    assert got.integrator == "backward_euler"
    assert list(cfg.prefilter.num) == pf[0] and list(cfg.prefilter.den) == pf[1]
    # the non-controller sections are the base's
    assert cfg.limits.power_max_mw == base.limits.power_max_mw
    assert cfg.calibration.samples == base.calibration.samples


def test_engine_rejects_a_bad_prefilter(tmp_path):
    from retherm.synthesis.errors import SynthesisError

    base = load_base(ROOT / "config" / "paper_pid.toml")
    with pytest.raises((SynthesisError, ValueError), match="prefilter"):
        write_config(tmp_path / "x.toml", PAPER_PID, ([1.0], [1.0, -1.2]), base, {})


@pytest.mark.parametrize("name", ["controller.toml", "controller_time.toml"])
def test_shipped_config_loads_and_meets_its_acceptance(name):
    path = ROOT / "config" / name
    if not path.exists():
        pytest.skip(f"{path} not generated yet (python tools/synth.py)")
    cfg = core.LoadEngineConfigFile(str(path))
    pid = read_pid(cfg)
    uset = UncertaintySet.paper()
    if "paper Table 1" not in path.read_text():
        pytest.skip(f"{path} was synthesised for another uncertainty set")
    assert robust_stability(pid, uset).stable
    assert worst_case(pid, uset).gamma <= worst_case(PAPER_PID, uset).gamma * (1 + 1e-6)


def test_shipped_time_design_improves_on_the_paper():
    path = ROOT / "config" / "controller_time.toml"
    if not path.exists():
        pytest.skip("config/controller_time.toml not generated yet")
    if "paper Table 1" not in path.read_text():
        pytest.skip("synthesised for another uncertainty set")
    from retherm.synthesis.verify import time_domain

    uset = UncertaintySet.paper()
    mine = time_domain(core.LoadEngineConfigFile(str(path)), uset)
    paper = time_domain(core.LoadEngineConfigFile(str(ROOT / "config" / "paper_pid.toml")), uset)
    r0, m0 = paper.true_worst_rise_ms, paper.true_worst_overshoot_pct
    r1, m1 = mine.true_worst_rise_ms, mine.true_worst_overshoot_pct
    assert r1 <= r0 and m1 <= m0 and (r1 < r0 or m1 < m0)
    assert mine.faults == 0


def test_paper_pid_time_domain_matches_facts():
    from retherm.synthesis.verify import time_domain

    cfg = core.LoadEngineConfigFile(str(ROOT / "config" / "paper_pid.toml"))
    td = time_domain(cfg, UncertaintySet.paper())
    assert td.true_worst_rise_ms == pytest.approx(45.53, abs=0.02)
    assert td.true_at_rise[:2] == pytest.approx((7.27, 0.33), abs=0.01)
    assert td.true_worst_overshoot_pct == pytest.approx(22.5, abs=0.05)
    assert td.true_at_overshoot == pytest.approx((77.65, 1.5057, 50.0), abs=0.01)
    assert np.isfinite(td.true_worst_t95_ms)


def _cli(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "synth.py"), *args], capture_output=True, text=True, timeout=120
    )


def test_cli_help_and_bad_input():
    r = _cli("--help")
    assert r.returncode == 0 and "--objective" in r.stdout
    r = _cli("--models", "/nonexistent/models.json", "--quiet")
    assert r.returncode == 2 and "/nonexistent/models.json" in r.stderr
    r = _cli("--objective", "nope")
    assert r.returncode == 2


def test_cli_writes_a_config_the_engine_loads(tmp_path):
    out = tmp_path / "controller.toml"
    r = _cli("--paper-ranges", "--starts", "2", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    cfg = core.LoadEngineConfigFile(str(out))
    text = out.read_text()
    assert "[provenance]" in text and "gamma = " in text and "models_sha256" in text
    pid = read_pid(cfg)
    assert worst_case(pid, UncertaintySet.paper()).gamma < 5.258


@pytest.mark.parametrize("name", ["controller.toml", "controller_time.toml"])
def test_engine_binary_checks_the_shipped_config(name):
    engine = ROOT / "build" / "retherm-engine"
    path = ROOT / "config" / name
    if not engine.exists() or not path.exists():
        pytest.skip("engine binary or config not built yet")
    r = subprocess.run([str(engine), "--config", str(path), "--check"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr


def _main(capsys, *args) -> tuple[int, str, str]:
    """synth's main in this process (its imports are paid once): exit status, stdout, stderr."""
    from retherm.synthesis.cli import main

    try:
        rc = main(list(args))
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ("ws_num = [nan, 1.0]", "finite and non-empty"),
        ("ws_num = []", "finite and non-empty"),
        ("wk_num = [0.0, 0.0]", "wk_num is zero"),
        ("ws_num = 5", "weights.ws_num = 5: must be an array of numbers"),
        ('wr_den = [1.0, "x"]', "must be an array of numbers"),
        ("wk_den = [true, 0.5]", "must be an array of numbers"),
    ],
)
def test_cli_refuses_bad_weights_naming_the_key(tmp_path, capsys, weights, message):
    w = tmp_path / "w.toml"
    w.write_text(f"[weights]\n{weights}\n")
    rc, _, err = _main(capsys, "--paper-ranges", "--quiet", "--weights", str(w), "--out", str(tmp_path / "c.toml"))
    assert rc == 2 and message in err and str(w) in err, err
    assert not (tmp_path / "c.toml").exists()


def test_cli_refuses_bad_options_and_outputs_before_the_synthesis(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("keep")
    out = str(tmp_path / "c.toml")
    for argv, message in (
        (["--seed", "-1"], "--seed -1: must be >= 0"),
        (["--objective", "time", "--gamma-max", "-1"], "--gamma-max -1.0: must be > 0"),
        (["--objective", "time", "--gamma-max", "nan"], "--gamma-max nan"),
        (["--objective", "model_based", "--noise-c", "nan"], "--noise-c nan"),
        (["--out", str(tmp_path)], "is a directory"),
        (["--out", str(a_file / "c.toml")], "cannot be created"),
        (["--plots", str(a_file)], "--plots"),
        (["--json", str(tmp_path)], "--json"),
    ):
        rc, stdout, err = _main(capsys, "--paper-ranges", "--quiet", "--out", out, *argv)
        assert rc == 2 and message in err, (argv, err)
        assert "synthesis:" not in stdout, argv  # refused before any synthesis ran
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"] and a_file.read_text() == "keep"


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("true", "is True, not a finite number"),
        ('"12"', "is '12', not a finite number"),
        ("NaN", "is nan, not a finite number"),
        ("1e6", "must be in (0, 100]"),
    ],
)
def test_a_models_file_value_is_a_finite_number_the_plant_accepts(tmp_path, capsys, value, message):
    m = tmp_path / "models.json"
    summary = '"summary": {"tau_ms": {"min": 7.27, "max": 77.65}, "kappa": {"min": 0.33, "max": VALUE}}'
    band = '"correlation": {"slope_per_s": 17.33, "intercept": 0.36, "band": 0.2}'
    m.write_text("{" + summary.replace("VALUE", value) + ", " + band + "}")
    rc, _, err = _main(capsys, "--models", str(m), "--quiet", "--out", str(tmp_path / "c.toml"))
    assert rc == 2 and "summary.kappa.max" in err and message in err, err
