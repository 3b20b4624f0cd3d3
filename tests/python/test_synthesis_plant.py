"""The plant family, the PID form and the uncertainty set."""

import json

import numpy as np
import pytest
from retherm.synthesis import PAPER_PID, UncertaintySet, UncertaintySetError, plant_coefficients
from retherm.synthesis.pid import Pid


def test_plant_matches_exact_sampling_with_three_sample_average():
    tau_ms, kappa, ts = 20.0, 0.7, 1e-3
    b0, b1, a1 = plant_coefficients(tau_ms, kappa)
    # simulate the continuous plant exactly at 3 kHz, average the 3 samples of each period
    rng = np.random.default_rng(0)
    u = rng.uniform(0, 100, 60)
    x, y = 0.0, []
    for k in range(60):
        acc = 0.0
        for _ in range(3):
            e = np.exp(-ts / 3 / (tau_ms * 1e-3))
            x = e * x + kappa * (1 - e) * u[k]
            acc += x
        y.append(acc / 3)  # measured at instant k+1 (command k was applied over the period)
    y = np.r_[0.0, y]
    yhat = np.zeros_like(y)
    for k in range(1, y.size):
        yhat[k] = -a1 * yhat[k - 1] + b0 * u[k - 1] + (b1 * u[k - 2] if k >= 2 else 0.0)
    np.testing.assert_allclose(yhat, y, rtol=1e-12, atol=1e-12)
    assert (b0 + b1) / (1 + a1) == pytest.approx(kappa, rel=1e-12)


def test_pid_transfer_function_matches_the_engine_difference_equations():
    import retherm._core as core

    pid = PAPER_PID
    cfg = core.PidConfig()
    cfg.kp_mw_per_c, cfg.ti_s, cfg.td_s, cfg.ts_s = pid.kp_mw_per_c, pid.ti_s, pid.td_s, pid.ts_s
    cfg.u_min_mw, cfg.u_max_mw = -1e4, 1e4
    cfg.anti_windup = core.AntiWindup.kNone
    eng = core.Pid(cfg)
    e = np.sin(np.arange(40) * 0.3)
    u_engine = np.array([eng.Step(float(v)).u_mw for v in e])
    num, den = pid.tf_coefficients()
    from scipy.signal import lfilter

    np.testing.assert_allclose(lfilter(num, den, e), u_engine, rtol=1e-10, atol=1e-10)


def test_pid_forms_and_validation():
    for form in ("trapezoidal", "forward_euler", "backward_euler"):
        num, den = Pid(2.0, 5e-3, -0.5e-3, integrator=form).tf_coefficients()
        assert len(num) == 3 and list(den) == [1.0, -1.0, 0.0]
    with pytest.raises(ValueError, match="integrator"):
        Pid(1.0, 1e-3, 0.0, integrator="euler")
    with pytest.raises(ValueError, match="ti_s"):
        Pid(1.0, 0.0, 0.0)


def test_paper_band_is_clipped_to_the_kappa_range():
    u = UncertaintySet.paper()
    lo, hi = u.kappa_limits(np.array([7.27, 77.65]))
    assert lo[0] == pytest.approx(0.33) and hi[0] == pytest.approx(17.33 * 7.27e-3 + 0.56)
    assert lo[1] == pytest.approx(17.33 * 77.65e-3 + 0.16) and hi[1] == pytest.approx(1.86)


def _models(tmp_path, doc):
    p = tmp_path / "models.json"
    p.write_text(json.dumps(doc))
    return p


def test_models_json_is_read(tmp_path):
    doc = {
        "summary": {"tau_ms": {"min": 8.0, "max": 70.0}, "kappa": {"min": 0.4, "max": 1.7}},
        "correlation": {"slope_per_s": 17.0, "intercept": 0.35, "band": 0.25},
    }
    u = UncertaintySet.from_models_json(_models(tmp_path, doc))
    assert (u.tau_min_ms, u.tau_max_ms, u.kappa_min, u.kappa_max) == (8.0, 70.0, 0.4, 1.7)
    assert u.band == 0.25 and len(u.sha256) == 64


def test_models_json_missing_key_is_named(tmp_path):
    doc = {"summary": {"tau_ms": {"min": 8.0, "max": 70.0}}, "correlation": {}}
    with pytest.raises(UncertaintySetError, match=r"models\.json: missing key 'summary\.kappa'"):
        UncertaintySet.from_models_json(_models(tmp_path, doc))
    doc["summary"]["kappa"] = {"min": 0.4, "max": 1.7}
    doc["correlation"] = {"slope_per_s": None, "intercept": 0.3, "band": 0.2}
    with pytest.raises(UncertaintySetError, match="correlation.slope_per_s"):
        UncertaintySet.from_models_json(_models(tmp_path, doc))


def test_empty_band_is_rejected():
    with pytest.raises(UncertaintySetError, match="leaves"):
        UncertaintySet(7.0, 80.0, 0.33, 0.5, 17.33, 0.36, 0.05)
