#!/usr/bin/env python3
"""Benchmarks of the synthesis: batched norm vs SLICOT ab13dd, and the whole synthesis.

Prints figures; asserts nothing.  Run from the repository root::

    .venv/bin/python benchmarks/bench_synth.py            # norms + H-inf synthesis
    .venv/bin/python benchmarks/bench_synth.py --time     # also the time objective
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

from retherm.synthesis import PAPER_PID, LoopFamily, UncertaintySet, hinfnorm_slicot, robust_synthesis  # noqa: E402
from retherm.synthesis.pid import Pid  # noqa: E402


def bench_norms(n_tau=20, n_kappa=5):
    uset = UncertaintySet.paper()
    fam = LoopFamily(*uset.grid(n_tau, n_kappa))
    n = len(fam)
    fam.norms(PAPER_PID)  # warm up
    reps = 5
    t = time.perf_counter()
    for _ in range(reps):
        g, _ = fam.norms(PAPER_PID)
    t_batch = (time.perf_counter() - t) / reps
    t = time.perf_counter()
    systems = [fam.state_space(i, PAPER_PID) for i in range(n)]
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    ref = np.array([hinfnorm_slicot(s)[0] for s in systems])
    t_slicot = time.perf_counter() - t
    rel = np.max(np.abs(g - ref) / ref)
    # the optimiser's setting: coarse grid, 12 zoom steps, 3 peaks per plant
    from retherm.synthesis.hinfnorm import default_grid

    fam_opt = LoopFamily(fam.tau_ms, fam.kappa, grid=default_grid(200), iterations=12)
    t = time.perf_counter()
    for _ in range(reps):
        v, _ = fam_opt.peaks(PAPER_PID, n_peaks=3)
    t_opt = (time.perf_counter() - t) / reps
    rel_opt = np.max(np.abs(v[:, 0] - ref) / ref)
    print(f"paper loop, {n} scenario plants (T_zw of order 8):")
    print(f"  batched grid + zoom (default grid): {t_batch * 1e3:8.2f} ms ({t_batch / n * 1e6:.0f} us per plant)")
    print(f"  batched, optimiser setting        : {t_opt * 1e3:8.2f} ms (max rel diff to ab13dd {rel_opt:.1e})")
    print(
        f"  SLICOT ab13dd (prebuilt ss)       : {t_slicot * 1e3:8.2f} ms "
        f"({t_slicot / n * 1e6:.0f} us per plant); building the ss models {t_build * 1e3:.0f} ms"
    )
    print(
        f"  speed-up vs ab13dd alone          : {t_slicot / t_batch:8.1f}x (optimiser setting {t_slicot / t_opt:.1f}x)"
    )
    print(f"  max relative difference           : {rel:.2e}")
    print(f"  worst-case gamma of the paper PID  : {g.max():.6f} (ab13dd {ref.max():.6f})")


def bench_synthesis(starts):
    uset = UncertaintySet.paper()
    t = time.perf_counter()
    res = robust_synthesis(uset, Pid(1.0, 0.01, 0.0), n_starts=starts)
    dt = time.perf_counter() - t
    print(
        f"H-inf robust synthesis ({starts} starts, {res.iterations} round(s), "
        f"{res.scenarios[0].size} scenarios): {dt:.2f} s; gamma {res.gamma:.6f}, worst plant "
        f"{res.worst.gamma:.6f} at tau {res.worst.tau_ms:.2f} ms, kappa {res.worst.kappa:.3f}"
    )
    print(f"  {res.pid.describe()}")


def bench_time():
    from retherm.synthesis.timedesign import time_synthesis

    uset = UncertaintySet.paper()
    t = time.perf_counter()
    best, front, ref, info = time_synthesis(uset, PAPER_PID)
    dt = time.perf_counter() - t
    print(
        f"time objective: {dt:.2f} s, {info['evaluations']} objective evaluations of "
        f"{info['design_shots']} engine shots ({dt / info['evaluations'] * 1e3:.1f} ms each)"
    )
    print(
        f"  chosen: worst rise {best.worst_rise_ms:.2f} ms, worst M "
        f"{best.worst_overshoot_pct:.2f} % (paper {ref.worst_rise_ms:.2f} ms, "
        f"{ref.worst_overshoot_pct:.2f} %); front of {len(front)} points"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", action="store_true", help="also benchmark the time objective")
    ap.add_argument("--starts", type=int, default=8)
    args = ap.parse_args()
    bench_norms()
    bench_synthesis(args.starts)
    if args.time:
        bench_time()


if __name__ == "__main__":
    main()
