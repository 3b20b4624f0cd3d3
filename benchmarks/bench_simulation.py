#!/usr/bin/env python3
"""Speed of the simulated shots through the engine's C++ code (the bindings):
batched noise-free shots, single shots with traces, and a Python-driven
Engine.Step loop, each against real time. Prints figures; asserts nothing.

    .venv/bin/python benchmarks/bench_simulation.py
"""

from __future__ import annotations

import sys
import time

import numpy as np
import retherm as rt
from retherm.simulation import simulate_shot


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> int:
    cfg = rt.EngineConfig.Paper()
    rng = np.random.default_rng(0)
    n, dur = 2000, 200.0
    tau = rng.uniform(7.27, 77.65, n)
    kappa = np.clip(17.33 * tau * 1e-3 + 0.36 + rng.uniform(-0.2, 0.2, n), 0.33, 1.86)
    aim = rng.uniform(30, 50, n)
    tb = best_of(lambda: rt.SimulateShotMetrics(cfg, tau.tolist(), kappa.tolist(), aim.tolist(), dur))
    steps = n * (dur + 3)
    print(
        f"SimulateShotMetrics: {n} shots of {dur:.0f} ms in {tb * 1e3:.1f} ms = {tb / n * 1e6:.1f} us/shot,"
        f" {tb / steps * 1e9:.0f} ns per 1 ms engine step incl. 3 OA samples;"
        f" {steps * 1e-3 / tb:,.0f} x real time"
    )
    ts = best_of(lambda: simulate_shot(cfg, 22.0, 0.837, 30.0, dur), repeat=20)
    print(f"simulate_shot (with traces, metrics in Python): {ts * 1e3:.2f} ms/shot, {dur * 1e-3 / ts:,.0f} x real time")

    def python_loop():
        eng = rt.Engine(cfg)
        site = rt.ThermalSite(rt.ThermalSiteParams(22.0, 0.837, 20.0))
        g = cfg.calibration.grueneisen
        if not eng.StartShot(rt.ShotRequest(1, 30.0, dur), 0):
            raise RuntimeError("refused")
        p, seq = 0.0, 0
        for k in range(1, int(dur) + 20):
            for m in range(1, 4):
                site.Advance(p, 1e-3 / 3)
                eng.PushOaSample(rt.OaSample(seq, g.Gamma(site.temperature_c()), 1.0, (k - 1) * 1000 + m * 333))
                seq += 1
            out = eng.Step(k * 1000)
            p = out.power_mw
            if out.shot_ended:
                break

    tp = best_of(python_loop, repeat=3)
    print(
        f"Engine.Step driven from Python (3 OA samples per step): {tp / (dur + 3) * 1e6:.1f} us per step,"
        f" {dur * 1e-3 / tp:,.1f} x real time"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
