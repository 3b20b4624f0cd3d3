#!/usr/bin/env python3
"""What the command lease is worth: the engine stalled (as SIGSTOP and SIGCONT) at every instant of a shot's
first 40 ms, on fast, hot sites of the paper's band, with a laser bridge that honours each command's lease
(aom_command_t valid_for_us) and one that ignores it (holds the command until its 5 ms watchdog). Prints, per
site and aim, the worst true peak above the unstalled shot's, and where the stall began.

The engine's own code in simulation (SimulateShot, ShotSimulationOptions.engine_stall_at_ms / engine_stall_ms,
ignore_lease), with a 200 us actuation delay; the same over LCM is tests/python/test_lease_lcm.py.

    python benchmarks/bench_lease.py [--config config/model_based.toml] [--stall-ms 8] [--step-ms 0.1]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
import retherm._core as core  # noqa: E402
from tqdm import tqdm  # noqa: E402

# Fast sites toward the band's hot edge (Eq. 4's upper line at tau 7.27 ms is kappa 0.686), and two slower.
SITES = [(7.27, 0.686), (10.0, 0.73), (15.0, 0.80), (25.0, 0.97)]
AIMS = [40.0, 55.0]


def shot(cfg, tau, kappa, aim, ignore_lease, stall_at_ms=-1.0, stall_ms=0.0):
    o = core.ShotSimulationOptions()
    o.actuation_delay_us = 200.0
    o.ignore_lease = ignore_lease
    o.engine_stall_at_ms, o.engine_stall_ms = stall_at_ms, stall_ms
    req = core.ShotRequest(1, aim, 60.0, 0.0, 20.0)
    return core.SimulateShot(cfg, core.ThermalSiteParams(tau, kappa, 20.0), core.OaProbeParams(), req, o)


def worst(cfg, tau, kappa, aim, ignore_lease, stall_ms, instants):
    base = shot(cfg, tau, kappa, aim, ignore_lease)
    loop_start_ms = 0.2 - base.step_ms[0]  # the first step is at 0.2 ms of simulated time
    out = (-np.inf, 0.0, "")
    for at in instants:
        r = shot(cfg, tau, kappa, aim, ignore_lease, loop_start_ms + at, stall_ms)
        d = r.true_peak_c - base.true_peak_c
        if d > out[0]:
            out = (d, at, r.record.fault.name)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="config/model_based.toml", help="engine config (default: model_based)")
    ap.add_argument("--stall-ms", type=float, default=8.0, help="how long the engine stalls, ms (default 8)")
    ap.add_argument("--step-ms", type=float, default=0.1, help="stall instants this far apart, ms (default 0.1)")
    ap.add_argument("--span-ms", type=float, default=40.0, help="over the loop's first this many ms (default 40)")
    args = ap.parse_args(argv)
    if not (args.stall_ms > 0 and args.step_ms > 0 and args.span_ms > 0):
        ap.error("--stall-ms, --step-ms and --span-ms must be positive")
    cfg = core.LoadEngineConfigFile(args.config)
    instants = np.arange(0.0, args.span_ms, args.step_ms)
    print(
        f"{args.config}: engine stalled {args.stall_ms} ms from every {args.step_ms} ms of the loop's first "
        f"{args.span_ms} ms; the worst true peak above the unstalled shot's (degC), and the stall's start (ms)"
    )
    print(f"  {'tau ms':>6} {'kappa':>6} {'aim':>4} | {'lease':>7} {'at':>5} | {'ignored':>7} {'at':>5}")
    cases = [(t, k, a) for t, k in SITES for a in AIMS]
    for tau, kappa, aim in tqdm(cases, desc="sites", file=sys.stderr):
        leased = worst(cfg, tau, kappa, aim, False, args.stall_ms, instants)
        held = worst(cfg, tau, kappa, aim, True, args.stall_ms, instants)
        site = f"  {tau:6.2f} {kappa:6.3f} {aim:4.0f}"
        tqdm.write(f"{site} | {leased[0]:+7.2f} {leased[1]:5.1f} | {held[0]:+7.2f} {held[1]:5.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
