"""The per-shot figures of a campaign on hand-made traces with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from retherm.aom_command_t import aom_command_t
from retherm.campaign.figures import first_crossing_ms, physical_bound_ms, shot_figures

CAL, CTL, DONE = aom_command_t.STATE_CALIBRATING, aom_command_t.STATE_CONTROLLING, aom_command_t.STATE_DONE


def trace(y_loop, p_loop):
    """A shot_result_t-like trace: 2 calibration steps (t = -2, -1), then the loop from t = 0 and a DONE step."""
    n = len(y_loop)
    t = np.arange(-2, n + 1, dtype=float)
    y = np.concatenate([[np.nan, np.nan], y_loop, [y_loop[-1]]])
    p = np.concatenate([[0.0, 0.0], p_loop, [0.0]])
    s = np.array([CAL, CAL] + [CTL] * n + [DONE])
    return t, y, p, s


def test_ramp_then_hold_has_known_rise_t99_ratio_and_no_overshoot():
    # 20 -> 40 degC linearly over 20 ms (1 degC/ms), then held at 40.
    y = np.concatenate([20.0 + np.arange(21.0), np.full(80, 40.0)])
    p = np.concatenate([np.full(21, 120.0), np.full(80, 30.0)])
    f = shot_figures(*trace(y, p), aim_c=40.0, start_c=20.0, tau_ms=20.0, kappa_c_per_mw=0.553, power_max_mw=120.0)
    assert f.t_rise_ms == pytest.approx(20.0)
    assert f.t99_ms == pytest.approx(19.8)  # 99 % of the 20 degC rise at 1 degC/ms
    assert f.overshoot_pct == pytest.approx(0.0)
    assert f.t_ratio_pct == pytest.approx(100.0)
    assert f.peak_temperature_c == pytest.approx(40.0)
    assert f.peak_power_mw == 120.0
    assert f.mean_power_mw == pytest.approx((21 * 120.0 + 80 * 30.0) / 101)
    assert f.energy_mj == pytest.approx((21 * 120.0 + 80 * 30.0) * 1e-3)
    assert f.time_at_limit_ms == 21.0
    bound = -20.0 * math.log(1 - 0.99 * 20.0 / (120.0 * 0.553))
    assert f.bound_ms == pytest.approx(bound)
    assert f.t99_over_bound == pytest.approx(19.8 / bound)


def test_overshoot_and_ratio_of_a_known_peak():
    # reaches 50 at t = 10 (interpolated 9.5), peaks at 55, then 50 for the rest.
    y = np.concatenate([np.linspace(20, 47, 10), [52.0, 55.0], np.full(50, 50.0)])
    p = np.full(y.size, 50.0)
    f = shot_figures(*trace(y, p), aim_c=50.0, start_c=20.0, tau_ms=15.0, kappa_c_per_mw=0.416, power_max_mw=120.0)
    assert f.t_rise_ms == pytest.approx(9 + (50 - 47) / (52 - 47))
    assert f.overshoot_pct == pytest.approx(10.0)  # (55 - 50) / 50, the paper's M in absolute degC
    k = 10  # the first sample at or above the aim; the final DONE step is not a control step (as in the engine)
    assert f.t_ratio_pct == pytest.approx(np.mean(y[k:]) / 50.0 * 100)
    assert f.time_at_limit_ms == 0.0


def test_m_fit_of_a_polynomial_trace_is_its_own_peak():
    # a cubic is fitted exactly by the 7th-order polynomial: M_fit is the cubic's own maximum.
    t = np.arange(0, 101, dtype=float)
    x = t / 100.0
    y = 20.0 + 30.0 * (3 * x**2 - 2 * x**3) + 4.0 * x * (1 - x)  # max above 50 near x ~ 0.9
    peak = np.max(20.0 + 30.0 * (3 * (xs := np.linspace(0, 1, 200001)) ** 2 - 2 * xs**3) + 4.0 * xs * (1 - xs))
    s = np.full(t.size, CTL)
    f = shot_figures(
        t, y, np.full(t.size, 10.0), s, aim_c=45.0, start_c=20.0, tau_ms=20.0, kappa_c_per_mw=0.5, power_max_mw=120.0
    )
    assert f.m_fit_pct == pytest.approx((peak - 45.0) / 45.0 * 100, abs=1e-6)


def test_never_reached_and_unreachable_bound():
    y = np.full(50, 25.0)
    f = shot_figures(
        *trace(y, np.full(50, 120.0)), aim_c=40.0, start_c=20.0, tau_ms=20.0, kappa_c_per_mw=0.1, power_max_mw=120.0
    )
    assert math.isnan(f.t_rise_ms) and math.isnan(f.t99_ms) and math.isnan(f.t_ratio_pct)
    assert f.bound_ms == math.inf  # 120 mW x 0.1 degC/mW = 12 degC < 20 degC
    assert math.isnan(f.t99_over_bound)


def test_bound_is_the_first_order_step_response():
    tau, kappa, rise = 30.0, 0.9, 25.0
    t = physical_bound_ms(tau, kappa, rise, 120.0)
    assert 120.0 * kappa * (1 - math.exp(-t / tau)) == pytest.approx(0.99 * rise)
    with pytest.raises(ValueError, match="tau_ms > 0"):
        physical_bound_ms(0.0, kappa, rise, 120.0)


def test_crossing_interpolates_and_bad_traces_are_refused():
    assert first_crossing_ms([0, 1, 2], [20, 30, 40], 35.0) == pytest.approx(1.5)
    assert math.isnan(first_crossing_ms([0, 1], [20, 21], 35.0))
    t, y, p, s = trace(np.full(10, 30.0), np.full(10, 1.0))
    with pytest.raises(ValueError, match="one length"):
        shot_figures(t, y[:-1], p, s, 40.0, 20.0, 20.0, 0.5, 120.0)
    with pytest.raises(ValueError, match="above the start"):
        shot_figures(t, y, p, s, 20.0, 20.0, 20.0, 0.5, 120.0)
    with pytest.raises(ValueError, match="no finite samples"):
        shot_figures(t[:2], y[:2], p[:2], s[:2], 40.0, 20.0, 20.0, 0.5, 120.0)
