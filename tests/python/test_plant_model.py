"""The one Python formula of the sampled plant equals the C++ engine's view of
its simulated site, sample by sample, in closed loop."""

from __future__ import annotations

import numpy as np
import pytest
import retherm as rt
from retherm.plant_model import sampled_plant_coefficients
from retherm.simulation import simulate_shot


@pytest.mark.parametrize(("tau", "kappa"), [(7.27, 0.33), (22.0, 0.837), (77.65, 1.86)])
def test_engine_measurement_follows_the_sampled_model(tau, kappa):
    s = simulate_shot(None, tau, kappa, 45.0, duration_ms=120.0)
    ctl = s.state == int(rt.EngineState.kControlling)
    y = s.measured_temperature_c[ctl] - 20.0
    u = s.power_mw[ctl]
    b0, b1, a1 = (float(v) for v in sampled_plant_coefficients(tau, kappa))
    # y(k) = -a1 y(k-1) + b0 u(k-1) + b1 u(k-2), the loop starting at rest.
    pred = -a1 * y[1:-1] + b0 * u[1:-1] + b1 * u[:-2]
    np.testing.assert_allclose(y[2:], pred, rtol=0, atol=1e-11)
    assert np.ptp(u) > 10.0  # the record is excited


def test_bad_time_constant():
    with pytest.raises(ValueError, match="tau_ms must be > 0"):
        sampled_plant_coefficients(0.0, 1.0)
