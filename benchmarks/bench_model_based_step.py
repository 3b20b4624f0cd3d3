#!/usr/bin/env python3
"""Time of one control step of the model-based controller on this machine.

Each ``ModelBasedController.Step()`` is timed alone inside C++ (steady_clock,
``retherm._core.ModelBasedStepTimesNs``) in closed loop on the exact 1 kHz
model with 0.5 degC OA noise, over sites across the band, with the shipped
``config/model_based.toml``, lock-step and with a 400 us dead time reported off
the plan's nominal at every step. Prints p50 / p99 / p99.9 / max; asserts nothing
(the goal is p99 < 20 us; docs/model_based.md quotes the output).

    .venv/bin/python benchmarks/bench_model_based_step.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import retherm._core as core

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    cfg = core.LoadEngineConfigFile(str(ROOT / "config" / "model_based.toml"))
    mb = cfg.model_based
    # lock-step, and with a 400 us dead time whose every report differs from the plan's nominal (each step
    # then recomputes its candidates' coefficients: the worst case of the cost)
    for dead_time_us in (0.0, 400.0):
        times = []
        for i, (tau, kappa, rise) in enumerate(
            ((7.27, 0.33, 30.0), (7.27, 0.686, 10.0), (22.0, 0.837, 20.0), (77.65, 1.506, 30.0), (77.65, 1.86, 10.0))
        ):
            times.append(
                np.asarray(core.ModelBasedStepTimesNs(mb, tau, kappa, rise, 200, 200, 0.5, i + 1, dead_time_us))
            )
        t = np.concatenate(times) * 1e-3
        q = np.percentile(t, [50, 99, 99.9])
        print(
            f"model-based step ({mb.n_tau} time constants), dead time {dead_time_us:g} us, {t.size} steps in closed"
            f" loop: p50 {q[0]:.2f} us, p99 {q[1]:.2f} us, p99.9 {q[2]:.2f} us, max {t.max():.2f} us (goal p99 < 20 us)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
