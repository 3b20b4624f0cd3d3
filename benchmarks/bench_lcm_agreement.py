#!/usr/bin/env python3
"""The model-based controller over LCM against the lock-step simulation.

Engine and plant as two processes over LCM udpm (ttl=0, a random port), the
plant with 0.5 degC OA noise, the shipped ``config/model_based.toml``: the
paper's three sites (Fig. 8) and the band's four corners at 30 and 50 degC, one
shot each, beside ``SimulateShot`` of the same site with the same noise level
over 20 noise seeds (the LCM shot is one more realisation, on two free-running
clocks). Compared on the
measured temperature (all that the shot result carries): the first time it
covers 95 % of the rise (the steep, full-power part) and the mean over the hold
(from 30 ms on) against the aim, as % of the rise. A shot that a host stall of
this VM faults (OA timeout or deadline, laser off) is repeated, up to 6 times,
and reported. Prints a table; asserts nothing.

    .venv/bin/python benchmarks/bench_lcm_agreement.py
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import retherm._core as core
from retherm.processes import ProcessGroup
from retherm.simulation import PAPER_CASES, simulate_shot
from retherm.synthesis import UncertaintySet
from retherm.transport import EngineClient, free_lcm_url, shot_with_repeats

ROOT = Path(__file__).resolve().parents[1]
NOISE_C = 0.5


def first_at(t_ms, temperature_c, level_c):
    i = np.flatnonzero((np.asarray(t_ms) >= 0) & (np.asarray(temperature_c) >= level_c))
    return float(np.asarray(t_ms)[i[0]]) if i.size else math.inf


def main() -> int:
    config = ROOT / "config" / "model_based.toml"
    cfg = core.LoadEngineConfigFile(str(config))
    tau_c, kappa_c = UncertaintySet.paper().corners()
    sites = list(PAPER_CASES) + [(float(t), float(k), a) for a in (30.0, 50.0) for t, k in zip(tau_c[:4], kappa_c[:4])]
    url = free_lcm_url("239.255.76.67")
    rows, notes = [], []
    with tempfile.TemporaryDirectory() as logs, ProcessGroup(Path(logs)) as group:
        group.start_engine(config, url)
        client = EngineClient(url)
        client.wait_for_status(5.0)
        for i, (tau, kappa, aim) in enumerate(sites):
            plant = group.start_plant(tau, kappa, url, noise_c=NOISE_C, seed=i + 1, name=f"plant{i}")
            time.sleep(0.2)
            results = shot_with_repeats(client, aim, 200.0, 100 * (i + 1), 6, cool_s=0.5, timeout_s=5.0)
            client.reset()
            for attempt, stalled in enumerate(results[:-1]):
                notes.append(f"site {i + 1} attempt {attempt + 1}: {stalled.fault} ({stalled.reason})")
            res = results[-1]
            group.stop(plant)
            rise = aim - 20.0
            tr = res.trace
            t_l = first_at(tr["t_ms"], tr["temperature_c"], 20.0 + 0.95 * rise)
            hold_l = np.nanmean(tr["temperature_c"][tr["t_ms"] >= 30.0])
            t_s, hold_s = [], []
            for seed in range(1, 21):
                sim = simulate_shot(cfg, tau, kappa, aim, 200.0, noise_c=NOISE_C, seed=1000 * (i + 1) + seed)
                t_s.append(first_at(sim.t_ms, sim.measured_temperature_c, 20.0 + 0.95 * rise))
                hold_s.append(np.nanmean(sim.measured_temperature_c[sim.t_ms >= 30.0]))
            rows.append(
                (
                    tau,
                    kappa,
                    aim,
                    res.outcome,
                    t_l,
                    np.median(t_s),
                    min(t_s),
                    max(t_s),
                    (hold_l - aim) / rise * 100,
                    (np.median(hold_s) - aim) / rise * 100,
                    res.peak_power_mw,
                )
            )
    print(f"model-based over LCM (plant noise {NOISE_C} degC) against SimulateShot, measured temperature")
    print(
        f"  {'tau':>6} {'kappa':>6} {'aim':>4} {'outcome':>8} | t95 ms: LCM  sim median [min, max] 20 seeds  |"
        f" outside +-1 ms | hold - aim, % of rise: LCM  sim  diff | peak mW"
    )
    worst_t, worst_h = 0.0, 0.0
    for tau, kappa, aim, outcome, t_l, t_m, t_lo, t_hi, h_l, h_s, p in rows:
        out = max(0.0, t_lo - t_l, t_l - t_hi)
        worst_t, worst_h = max(worst_t, out), max(worst_h, abs(h_l - h_s))
        print(
            f"  {tau:6.2f} {kappa:6.3f} {aim:4.0f} {outcome:>8} | {t_l:11.1f} {t_m:6.1f} [{t_lo:5.1f}, {t_hi:5.1f}]"
            f"            | {out:14.1f} | {h_l:26.2f} {h_s:5.2f} {h_l - h_s:5.2f} | {p:7.1f}"
        )
    print(
        f"  worst distance of the LCM t95 from the simulation's seed range {worst_t:.1f} ms (goal 1 ms);"
        f" worst |hold difference| {worst_h:.2f} % of the rise (goal 1 %)"
    )
    for n in notes:
        print(f"note: {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
