"""The model-based controller through the bindings: its config tool, the shipped
config, and shots that say which controller ran."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import retherm._core as core
from retherm.simulation import simulate_shot
from retherm.synthesis import UncertaintySet
from retherm.synthesis.configio import load_base
from retherm.synthesis.model_based import band_figures, model_based_config

ROOT = Path(__file__).resolve().parents[2]


def test_shipped_config_loads_and_runs_the_model_based_controller():
    cfg = core.LoadEngineConfigFile(str(ROOT / "config" / "model_based.toml"))
    assert cfg.controller_type == core.ControllerType.kModelBased
    paper = UncertaintySet.paper()
    assert cfg.model_based.tau_min_ms == paper.tau_min_ms
    assert cfg.model_based.band_c_per_mw == paper.band
    shot = simulate_shot(cfg, 22.0, 0.837, 40.0, noise_c=0.5, seed=3)
    assert int(shot.fault) == 0
    rows = core.SimulateShotBatch(cfg, [22.0], [0.837], [40.0], [3], 0.5, 200.0)
    col = list(core.SHOT_BATCH_COLUMNS).index
    assert rows[0, col("controller_used")] == int(core.ControllerUsed.kModelBased)
    assert rows[0, col("above_limit")] == 0
    assert math.isnan(rows[0, col("fallback_ms")])


def test_band_comes_from_models_json(tmp_path):
    models = tmp_path / "models.json"
    models.write_text(
        json.dumps(
            {
                "summary": {"tau_ms": {"min": 9.0, "max": 60.0}, "kappa": {"min": 0.4, "max": 1.5}},
                "correlation": {"slope_per_s": 17.0, "intercept": 0.4, "band": 0.15},
            }
        )
    )
    out = tmp_path / "mb.toml"
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "synth.py"),
            "--objective",
            "model_based",
            "--models",
            str(models),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    cfg = core.LoadEngineConfigFile(str(out))
    mb = cfg.model_based
    assert (mb.tau_min_ms, mb.tau_max_ms, mb.kappa_min_c_per_mw, mb.kappa_max_c_per_mw) == (9.0, 60.0, 0.4, 1.5)
    assert (mb.slope_c_per_mw_s, mb.intercept_c_per_mw, mb.band_c_per_mw) == (17.0, 0.4, 0.15)
    assert "worst_t99_ms" in out.read_text()


def test_out_of_band_site_falls_back_and_the_record_says_why():
    base = load_base(ROOT / "config" / "paper_pid.toml")
    cfg = model_based_config(UncertaintySet.paper(), base)
    opt = core.ShotSimulationOptions()
    site = core.ThermalSiteParams(22.0, 2.2, 20.0)
    probe = core.OaProbeParams()
    probe.grueneisen = cfg.calibration.grueneisen
    r = core.SimulateShot(cfg, site, probe, core.ShotRequest(1, 40.0, 100.0, 0.0, 20.0), opt)
    rec = r.record
    assert rec.controller_used == core.ControllerUsed.kModelBasedThenPid
    assert "fallback to the PID" in rec.controller_reason
    assert 0 < rec.fallback_ms < 10
    assert np.max(r.power_mw) <= cfg.limits.power_max_mw


def test_band_figures_of_the_default_design_have_no_fallback_or_fault():
    base = load_base(ROOT / "config" / "paper_pid.toml")
    cfg = model_based_config(UncertaintySet.paper(), base)
    fig = band_figures(cfg, UncertaintySet.paper(), n_tau=9, n_kappa=3)
    assert fig["faults"] == 0 and fig["fallbacks"] == 0
    assert fig["worst_t99_ms"] < 30.0
