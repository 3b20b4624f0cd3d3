"""The loop's dead time in the synthesis' plant model: the fractional delay of
``plant_model.sampled_plant_polynomials`` against a direct integration, and what it costs the PID (gamma,
robust stability, margins) as ``synth --dead-time-us`` reports it."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sg
from retherm.plant_model import sampled_plant_coefficients, sampled_plant_polynomials
from retherm.synthesis import PAPER_PID, UncertaintySet
from retherm.synthesis import cli as synth_cli
from retherm.synthesis.robust import worst_case
from retherm.synthesis.verify import margins, robust_stability


def integrate(tau_ms, kappa, u, d_us, n=3):
    """The averaged measurement y(k+1) of a first-order site whose command u(k) acts from t_k + d, by hand."""
    tau, d, h = tau_ms * 1e-3, d_us * 1e-6, 1e-3 / n
    x, ys = 0.0, []

    def adv(x, p, dt):
        a = np.exp(-dt / tau)
        return a * x + (1 - a) * kappa * p

    for k in range(len(u)):
        prev = u[k - 1] if k else 0.0
        t, samples = 0.0, []
        for m in range(1, n + 1):
            tm = m * h
            if t < d <= tm:
                x = adv(adv(x, prev, d - t), u[k], tm - d)
            elif tm <= d:
                x = adv(x, prev, tm - t)
            else:
                x = adv(x, u[k], tm - t)
            t = tm
            samples.append(x)
        ys.append(np.mean(samples))
    return np.array(ys)


@pytest.mark.parametrize("d_us", [0.0, 1.0, 100.0, 333.4, 500.0, 900.0])
@pytest.mark.parametrize("tau_ms, kappa", [(7.27, 0.686), (40.0, 1.1)])
def test_the_fractional_delay_is_exact(tau_ms, kappa, d_us):
    u = np.random.default_rng(1).uniform(0, 120, 80)
    num, den = sampled_plant_polynomials(tau_ms, kappa, 1e-3, 3, d_us)
    y = sg.lfilter(np.r_[np.zeros(len(den) - len(num)), num], den, u)
    assert np.max(np.abs(integrate(tau_ms, kappa, u, d_us)[:-1] - y[1:])) < 1e-10


def test_no_dead_time_is_the_paper_structure():
    num, den = sampled_plant_polynomials(22.0, 0.837)
    b0, b1, a1 = sampled_plant_coefficients(22.0, 0.837)
    assert np.allclose(num, [b0, b1]) and np.allclose(den, [1.0, a1, 0.0])
    with pytest.raises(ValueError, match=r"dead_time_us = 1000.0 is invalid: must be in \[0, 1000\)"):
        sampled_plant_polynomials(22.0, 0.837, dead_time_us=1000.0)


def test_what_a_bridge_costs_the_paper_pid():
    u = UncertaintySet.paper()
    prev = None
    for d in (0.0, 150.0, 400.0):
        rs = robust_stability(PAPER_PID, u, n_tau=120, dead_time_us=d)
        mg = margins(PAPER_PID, u, dead_time_us=d)
        assert rs.stable
        if prev is not None:
            # the delay margin left is what there was, less the added dead time (same worst crossover)
            assert mg.delay_margin_ms == pytest.approx(prev[1].delay_margin_ms - (d - prev[0]) * 1e-3, abs=2e-3)
            assert rs.gain_margin_up < prev[2].gain_margin_up and mg.phase_margin_deg < prev[1].phase_margin_deg
            assert mg.ms > prev[1].ms
        prev = (d, mg, rs)
    # as measured (docs/synthesis.md): 0 us GM 7.44, PM 29.7 deg; 400 us GM 4.92, PM 27.6 deg
    assert prev[2].gain_margin_up == pytest.approx(4.92, abs=0.01)
    assert prev[1].phase_margin_deg == pytest.approx(27.63, abs=0.05)
    assert np.isfinite(worst_case(PAPER_PID, u, dead_time_us=400.0).gamma)


def test_a_dead_time_near_zero_is_continuous():
    u = UncertaintySet.paper()
    a, b = margins(PAPER_PID, u, dead_time_us=0.0), margins(PAPER_PID, u, dead_time_us=0.01)
    assert b.gain_margin == pytest.approx(a.gain_margin, rel=1e-4)
    assert b.phase_margin_deg == pytest.approx(a.phase_margin_deg, rel=1e-4)
    assert b.delay_margin_ms == pytest.approx(a.delay_margin_ms, abs=1e-4)


def test_synth_refuses_a_dead_time_beyond_one_period(capsys):
    with pytest.raises(SystemExit) as e:
        synth_cli.main(["--paper-ranges", "--dead-time-us", "150", "1000", "--out", "/nonexistent/x.toml"])
    assert e.value.code == 2
    assert "--dead-time-us 1000.0: must be a dead time in [0, 1000) us" in capsys.readouterr().err
