"""Gradient of the peak gain with respect to (Kp, Ti, Td) against finite differences."""

import numpy as np
import pytest
from retherm.synthesis import PAPER_PID, LoopFamily, UncertaintySet
from retherm.synthesis.pid import Pid


@pytest.mark.parametrize(
    "pid",
    [
        PAPER_PID,
        Pid(1.74, 13.6e-3, -0.5e-3),
        Pid(1.2, 8e-3, 0.2e-3, integrator="forward_euler"),
        Pid(2.5, 6e-3, -0.3e-3, integrator="backward_euler"),
    ],
)
@pytest.mark.parametrize("channels", ["d", "rd"])
def test_peak_gradient_matches_finite_differences(pid, channels):
    tau, kap = UncertaintySet.paper().grid(5, 3)
    fam = LoopFamily(tau, kap, channels=channels)
    vals, freqs = fam.peaks(pid, n_peaks=1)
    assert np.all(np.isfinite(vals))
    grad = fam.gradient(pid, freqs)[:, 0]
    x = pid.params
    fd = np.empty_like(grad)
    for j in range(3):
        h = np.zeros(3)
        h[j] = 1e-6 * abs(x[j])
        up = fam.peaks(pid.with_params(x + h), n_peaks=1)[0][:, 0]
        dn = fam.peaks(pid.with_params(x - h), n_peaks=1)[0][:, 0]
        fd[:, j] = (up - dn) / (2 * h[j])
    scale = np.abs(fd).max(axis=0)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * scale.max())


def test_gradient_at_fixed_frequency_matches_finite_differences():
    fam = LoopFamily([10.0, 60.0], [0.5, 1.6])
    w = np.array([[0.01, 0.3, 2.8], [0.002, 1.0, 3.1]])
    _, g = fam.sigma_grad(PAPER_PID, w)
    x = PAPER_PID.params
    for j in range(3):
        h = np.zeros(3)
        h[j] = 1e-5 * abs(x[j])
        fd = (fam.sigma(PAPER_PID.with_params(x + h), w) - fam.sigma(PAPER_PID.with_params(x - h), w)) / (2 * h[j])
        np.testing.assert_allclose(g[..., j], fd, rtol=1e-6, atol=1e-9)
