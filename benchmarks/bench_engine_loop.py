#!/usr/bin/env python3
"""Measure the real-time engine over real LCM: wake-up latency of the 1 kHz
control loop, missed periods, one-way LCM latencies (OA samples to the engine,
AOM commands to the plant), and the spread of shot metrics over LCM against
the lock-step simulation of the same engine code.

Prints the figures; asserts nothing. Example:
    .venv/bin/python benchmarks/bench_engine_loop.py --shots 10 --seconds 20
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from retherm.processes import REPO, ProcessGroup
from retherm.simulation import PAPER_CASES, simulate_shot
from retherm.transport import EngineClient
from tqdm import tqdm

ENGINE_RE = re.compile(
    r"stopped after (\d+) cycles; wake-up latency p50 (\d+) us, p99 (\d+) us, max (\d+) us, (\d+) missed periods;"
    r" OA samples (\d+) \(lost (\d+), queue overflow (\d+)\); OA one-way LCM latency p50 (\d+) us, p99 (\d+) us,"
    r" max (\d+) us")
PLANT_RE = re.compile(r"AOM one-way LCM latency p50 (\d+) us, p99 (\d+) us, max (\d+) us")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shots", type=int, default=10, help="shots per paper site (default 10)")
    ap.add_argument("--seconds", type=float, default=20.0, help="minimum run time of the loop (default 20)")
    ap.add_argument("--lcm-url", default="udpm://239.255.76.69:7671?ttl=0")
    ap.add_argument("--config", default=str(REPO / "config" / "paper_pid.toml"))
    args = ap.parse_args(argv)

    logs = Path(tempfile.mkdtemp(prefix="retherm-bench-"))
    results = {}
    faults = []
    t0 = time.monotonic()
    with ProcessGroup(logs) as group:
        group.start_engine(args.config, args.lcm_url)
        client = EngineClient(args.lcm_url)
        client.wait_for_status(5.0)
        bar = tqdm(total=args.shots * len(PAPER_CASES), desc="shots over LCM", unit="shot")
        for i, (tau, kappa, aim) in enumerate(PAPER_CASES):
            plant = group.start_plant(tau, kappa, args.lcm_url, name=f"plant{i}")
            time.sleep(0.2)
            rises, ms = [], []
            for _ in range(args.shots):
                out = client.shot(aim, 100.0)
                if out.outcome != "DONE":
                    faults.append(f"{out.outcome} {out.fault}: {out.reason}")
                else:
                    rises.append(out.t_rise_ms)
                    ms.append(out.overshoot_pct)
                client.reset()
                time.sleep(max(0.3, 6 * tau * 1e-3))  # cool down to room temperature
                bar.update()
            results[(tau, kappa, aim)] = (rises, ms)
            # The plant's exit line carries its AOM latency.
            group.stop(plant)
        bar.close()
        while time.monotonic() - t0 < args.seconds:
            time.sleep(0.2)
        group.close()

    eng = ENGINE_RE.search((logs / "engine.log").read_text())
    if not eng:
        print("could not parse the engine's exit line:\n" + (logs / "engine.log").read_text(), file=sys.stderr)
        return 1
    g = [int(x) for x in eng.groups()]
    print(f"\nmachine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (1 min) at the end")
    print(f"control loop: {g[0]} cycles ({g[0] / 1000:.1f} s), wake-up latency p50 {g[1]} us, p99 {g[2]} us,"
          f" max {g[3]} us, {g[4]} missed periods")
    print(f"OA samples: {g[5]} received, {g[6]} lost, {g[7]} queue overflows;"
          f" OA -> engine one-way latency p50 {g[8]} us, p99 {g[9]} us, max {g[10]} us")
    for i in range(len(PAPER_CASES)):
        m = PLANT_RE.search((logs / f"plant{i}.log").read_text())
        if m:
            print(f"plant {i}: AOM command -> plant one-way latency p50 {m[1]} us, p99 {m[2]} us, max {m[3]} us")
    print("\nshots over LCM vs the lock-step simulation (same engine code), measured temperature:")
    print(f"{'tau':>5} {'kappa':>6} {'aim':>4} | {'rise mean':>9} {'std':>5} {'sim':>6} | {'M mean':>6} {'std':>5}"
          f" {'sim':>5}")
    for (tau, kappa, aim), (rises, ms) in results.items():
        if len(rises) < 2:
            print(f"{tau:5.0f} {kappa:6.3f} {aim:4.0f} | fewer than 2 shots finished")
            continue
        sim = simulate_shot(None, tau, kappa, aim, 100.0).engine_metrics
        print(f"{tau:5.0f} {kappa:6.3f} {aim:4.0f} | {statistics.mean(rises):9.2f} {statistics.stdev(rises):5.2f}"
              f" {sim.t_rise_ms:6.2f} | {statistics.mean(ms):6.2f} {statistics.stdev(ms):5.2f}"
              f" {sim.overshoot_pct:5.2f}")
    print(f"shots that did not end DONE: {len(faults)} of {args.shots * len(PAPER_CASES)}")
    for f in faults:
        print(f"  {f}")
    print(f"\nlogs: {logs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
