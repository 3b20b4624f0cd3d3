"""retherm.campaign.true_dose: the true dose of a shot over LCM from the plant's truth reports, by the engine's
own constants and tissue rule, against the closed form of a held temperature and the simulation's rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from retherm import _core
from retherm.campaign.true_dose import true_dose_of_plant_truth


def rows(temps_c, powers_mw, t0_us=5_000_000, dt_us=1000):
    return [(t0_us + i * dt_us, t, p) for i, (t, p) in enumerate(zip(temps_c, powers_mw))]


def test_a_held_temperature_gives_its_rate_times_the_irradiation():
    cfg = _core.DoseConfig()
    # at rest, 100 reports at 55 degC while the laser is on, then off: from the last report before it came on
    # (20 degC) to half-way to the first after it went off (55 still, the site cools after)
    temps = [20.0] * 5 + [55.0] * 101 + [50.0] * 5
    powers = [0.0] * 5 + [60.0] * 100 + [0.0] * 6
    got = true_dose_of_plant_truth(cfg, 20.0, rows(temps, powers))
    r20, r55 = _core.ArrheniusRatePerS(cfg, 20.0), _core.ArrheniusRatePerS(cfg, 55.0)
    want = 0.5 * (r20 + r55) * 1e-3 + r55 * 0.0995  # the first trapezoid from rest, then 99.5 ms held
    assert got == pytest.approx(want, rel=1e-12)


def test_the_reports_own_stamps_and_the_tissue_rule_are_used():
    cfg = _core.DoseConfig()
    cfg.tissue_rise_factor, cfg.tissue_offset_c = 1.2, 0.5
    temps, powers = [37.0, 52.0, 52.0, 52.0], [0.0, 40.0, 40.0, 0.0]
    stamps = [0, 1000, 4000, 5000]  # a report lost: 3 ms between two
    got = true_dose_of_plant_truth(cfg, 37.0, [(u, t, p) for u, t, p in zip(stamps, temps, powers)])
    rate = [_core.ArrheniusRatePerS(cfg, _core.TissueTemperatureC(cfg, t, 37.0)) for t in temps]
    want = sum(0.5 * (rate[i] + rate[i + 1]) * (stamps[i + 1] - stamps[i]) * 1e-6 for i in range(2))
    want += rate[2] * 500e-6  # half-way to the first report without power, still at 52 degC
    assert got == pytest.approx(want, rel=1e-12)
    assert _core.TissueTemperatureC(cfg, 52.0, 37.0) == pytest.approx(37.0 + 1.2 * 15.0 + 0.5)


@pytest.mark.parametrize(
    "powers, why",
    [([0.0] * 6, "the laser never on"), ([0.0, 50.0, 50.0, 50.0, 50.0, 50.0], "the laser not off again")],
)
def test_rows_without_a_whole_irradiation_give_nan(powers, why):
    assert math.isnan(true_dose_of_plant_truth(_core.DoseConfig(), 20.0, rows([50.0] * 6, powers))), why
    assert math.isnan(true_dose_of_plant_truth(_core.DoseConfig(), 20.0, [])), "no rows"


def test_a_step_at_0_mw_mid_shot_does_not_end_it():
    """A controller may command 0 mW for a step at its hold (the model-based one did over LCM, 17 ms into a
    shot: the first report without power had put its true dose at 0.05 of the target)."""
    cfg = _core.DoseConfig()
    temps = np.r_[np.full(3, 20.0), np.full(60, 55.0), np.full(3, 40.0)]
    powers = np.r_[np.zeros(3), np.full(60, 50.0), np.zeros(3)]
    whole = true_dose_of_plant_truth(cfg, 20.0, rows(temps, powers))
    powers[20] = 0.0  # one report of the hold without power
    assert true_dose_of_plant_truth(cfg, 20.0, rows(temps, powers)) == pytest.approx(whole, rel=1e-15)
    r55 = _core.ArrheniusRatePerS(cfg, 55.0)
    assert whole == pytest.approx(
        0.5 * (_core.ArrheniusRatePerS(cfg, 20.0) + r55) * 1e-3
        + r55 * 59e-3
        + 0.5 * (r55 + _core.ArrheniusRatePerS(cfg, 47.5)) * 0.5e-3,
        rel=1e-12,
    )
