"""The dose in simulation (the engine's own code, SimulateShot): the engine's estimate of each shot's dose
uncertainty from its calibration (ShotRecord.dose_rel_sd) is what the spread of the true dose shows, and more
calibration samples narrow both (docs/dose.md)."""

from __future__ import annotations

import numpy as np
import retherm._core as core
from retherm.campaign.true_dose import true_dose_at_laser_off

TAU_MS, KAPPA, AIM_C, TARGET, NOISE_C = 20.0, 0.553, 55.0, 1.0, 0.5


def shots(samples: int, n: int = 80):
    cfg = core.LoadEngineConfigFile("config/model_based.toml")
    cfg.calibration.samples = samples
    cfg.dose.calibration_samples = 0  # the dose-guided shots on these samples, not the config's own for them
    cfg.Validate()
    true, predicted = [], []
    for seed in range(1, n + 1):
        probe = core.OaProbeParams()
        probe.grueneisen = cfg.calibration.grueneisen
        probe.noise_c, probe.seed = NOISE_C, seed
        o = core.ShotSimulationOptions()
        o.timing_seed = seed
        req = core.ShotRequest(1, AIM_C, 50.0, 1000.0, 20.0, TARGET)
        r = core.SimulateShot(cfg, core.ThermalSiteParams(TAU_MS, KAPPA, 20.0), probe, req, o)
        assert int(r.record.fault) == 0 and r.record.dose_reached, r.record.reason
        trace = {"t_ms": np.asarray(r.t_ms), "state": np.asarray(r.state)}
        true.append(true_dose_at_laser_off(cfg, trace, np.asarray(r.true_temperature_c), 20.0))
        predicted.append(r.record.dose_rel_sd)
    return np.asarray(true) / TARGET, np.asarray(predicted)


def test_the_engines_dose_uncertainty_is_the_spread_the_true_dose_shows():
    told_by = {}
    for samples in (9, 63):
        ratio, predicted = shots(samples)
        seen = float(np.std(ratio))
        told = float(np.sqrt(np.mean(predicted**2)))
        print(f"{samples} samples: the engine's sd {told:.3f}, seen {seen:.3f}, mean ratio {ratio.mean():.3f}")
        assert 0.7 * seen <= told <= 1.3 * seen, (samples, told, seen)
        assert abs(ratio.mean() - 1.0) < 2.5 * seen / np.sqrt(ratio.size) + 0.03, ratio.mean()  # unbiased
        told_by[samples] = told
    # the sd goes as 1/sqrt(samples): 9 -> 63 is 2.6 times narrower
    assert 2.0 < told_by[9] / told_by[63] < 3.3


def test_a_dose_guided_shot_calibrates_on_the_doses_own_samples_and_traces_its_dose():
    """[dose] calibration_samples: only a dose-guided shot calibrates on them (their ms with the laser off before
    the loop), and its uncertainty narrows with them; the trace's dose column is the dose so far."""
    cfg = core.LoadEngineConfigFile("config/model_based.toml")
    base = cfg.calibration.samples
    cfg.dose.calibration_samples = 150
    cfg.Validate()
    probe = core.OaProbeParams()
    probe.grueneisen, probe.noise_c, probe.seed = cfg.calibration.grueneisen, NOISE_C, 3
    site = core.ThermalSiteParams(TAU_MS, KAPPA, 20.0)
    o = core.ShotSimulationOptions()
    fixed = core.SimulateShot(cfg, site, probe, core.ShotRequest(1, AIM_C, 50.0, 0.0, 20.0, 0.0), o).record
    guided = core.SimulateShot(cfg, site, probe, core.ShotRequest(2, AIM_C, 50.0, 1000.0, 20.0, TARGET), o).record
    before = {k: int(np.sum(r.trace["t_ms"] < 0)) for k, r in (("fixed", fixed), ("guided", guided))}
    assert before == {"fixed": base // 3 - 1, "guided": 150 // 3 - 1}, before
    assert guided.dose_reached and 0.0 < guided.dose_rel_sd < 0.06, guided.dose_rel_sd
    for r in (fixed, guided):
        dose = r.trace["dose"]
        assert dose[0] == 0.0 and np.all(np.diff(dose) >= 0.0)
        assert dose[-1] == np.float32(r.dose), (dose[-1], r.dose)
