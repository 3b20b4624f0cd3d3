#!/usr/bin/env python3
"""Dose-guided shots against fixed-time shots over the paper's band (issue 20): the engine's own code in
simulation (SimulateShot: the calibration with the probe's noise included, a 150 us bridge), sites drawn over the
band (campaign.sites.paper_band_sites), per config:

1. fixed-time shots at --aim-c for --duration-ms: the true thermal dose Omega (the Arrhenius integral of the
   site's true temperature at the control instants, the config's [dose], core.DoseAccumulator) at laser-off,
   and its spread over the sites;
2. dose-guided shots at the same aim whose target is the fixed-time shots' mean true dose: the engine ends the
   irradiation in the step where its measured Omega reaches the target; the true Omega at laser-off against
   the target (the goal: within +-15 % in 99 % of the shots), and the time it took.

Also the true dose with the cooling after laser-off (5 tau more), what the tissue gets in the end. Prints a
table, writes JSON with --out and a figure with --plot. Asserts nothing (exit 0; 2 on bad usage).

    python benchmarks/bench_dose.py [--sites 200] [--aim-c 55] [--duration-ms 100] [--plot dose.png]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "python"))
import retherm._core as core  # noqa: E402
from retherm.campaign.sites import paper_band_sites  # noqa: E402
from retherm.campaign.true_dose import true_dose_at_laser_off  # noqa: E402
from tqdm import tqdm  # noqa: E402

GOAL_REL = 0.15


def simulate(cfg, site, aim_c, duration_ms, dose_target, noise_c, seed, delay_us, start_c=20.0):
    o = core.ShotSimulationOptions()
    o.actuation_delay_us = delay_us
    o.timing_seed = seed
    o.extra_ms_after = 5.0 * site.tau_ms  # the cooling after laser-off
    probe = core.OaProbeParams()
    probe.grueneisen = cfg.calibration.grueneisen
    probe.noise_c = noise_c
    probe.seed = seed
    req = core.ShotRequest(1, aim_c, duration_ms, 1000.0 if dose_target > 0 else 0.0, start_c, dose_target)
    return core.SimulateShot(cfg, core.ThermalSiteParams(site.tau_ms, site.kappa_c_per_mw, start_c), probe, req, o)


def true_doses(cfg, r, start_c=20.0):
    """The true Omega at laser-off (the campaigns' rule, retherm.campaign.true_dose) and with the cooling after it
    (every step of the trace from the loop's start)."""
    trace = {"t_ms": np.asarray(r.t_ms), "state": np.asarray(r.state)}
    true_c = np.asarray(r.true_temperature_c)
    at_off = true_dose_at_laser_off(cfg, trace, true_c, start_c)
    acc = core.DoseAccumulator()
    acc.Begin(cfg.dose, start_c, cfg.ts_s)
    for k in np.flatnonzero(trace["t_ms"] >= 0.0):
        acc.Add(float(true_c[k]))
    return at_off, acc.omega()


def spread(x: np.ndarray) -> dict:
    m = float(np.mean(x))
    return {
        "mean": m,
        "cv_pct": float(np.std(x) / m * 100.0),
        "p1_rel": float(np.percentile(x, 1) / m),
        "p99_rel": float(np.percentile(x, 99) / m),
        "min_rel": float(np.min(x) / m),
        "max_rel": float(np.max(x) / m),
    }


def run(cfg, label, sites, args, bar):
    fixed, fixed_total = [], []
    for i, s in enumerate(sites):
        r = simulate(cfg, s, args.aim_c, args.duration_ms, 0.0, args.noise_c, args.seed + i, args.delay_us)
        if int(r.record.fault) == 0:
            a, b = true_doses(cfg, r)
            fixed.append(a)
            fixed_total.append(b)
        bar.update()
    fixed = np.asarray(fixed)
    target = float(np.mean(fixed))
    guided, guided_total, measured, t_dose, not_reached, predicted_sd = [], [], [], [], 0, []
    for i, s in enumerate(sites):
        r = simulate(cfg, s, args.aim_c, args.duration_ms, target, args.noise_c, args.seed + i, args.delay_us)
        bar.update()
        if int(r.record.fault) != 0:
            continue
        if not r.record.dose_reached:
            not_reached += 1
            continue
        a, b = true_doses(cfg, r)
        guided.append(a)
        guided_total.append(b)
        measured.append(r.record.dose)
        t_dose.append(r.record.t_dose_ms)
        predicted_sd.append(r.record.dose_rel_sd)
    ratio = np.asarray(guided) / target
    return {
        "config": label,
        "aim_c": args.aim_c,
        "duration_ms": args.duration_ms,
        "sites": len(sites),
        "fixed": {"n": int(fixed.size), **spread(fixed), "with_cooling": spread(np.asarray(fixed_total))},
        "target": target,
        "guided": {
            "n": int(ratio.size),
            "not_reached": not_reached,
            "within_goal_pct": float(np.mean(np.abs(ratio - 1.0) <= GOAL_REL) * 100.0),
            **spread(np.asarray(guided)),
            "ratio_p1": float(np.percentile(ratio, 1)),
            "ratio_p99": float(np.percentile(ratio, 99)),
            "measured_over_target_max": float(np.max(np.asarray(measured) / target)),
            "t_dose_ms_median": float(np.median(t_dose)),
            "t_dose_ms_p99": float(np.percentile(t_dose, 99)),
            # the engine's own estimate of each shot's dose sd from its calibration, against the spread seen
            "predicted_rel_sd_rms_pct": float(np.sqrt(np.mean(np.square(predicted_sd))) * 100.0),
            "observed_rel_sd_pct": float(np.std(ratio) * 100.0),
            "with_cooling": spread(np.asarray(guided_total)),
        },
        "_fixed": fixed.tolist(),
        "_guided": np.asarray(guided).tolist(),
    }


def plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 3.8), squeeze=False)
    for ax, r in zip(axes[0], results):
        bins = np.linspace(0.0, 2.5, 51)
        ax.hist(np.asarray(r["_fixed"]) / r["target"], bins=bins, alpha=0.6, label=f"fixed {r['duration_ms']:g} ms")
        ax.hist(np.asarray(r["_guided"]) / r["target"], bins=bins, alpha=0.6, label="dose-guided")
        ax.axvspan(1 - GOAL_REL, 1 + GOAL_REL, color="0.85", zorder=0, label="+-15 %")
        ax.set_title(f"{r['config']}: aim {r['aim_c']:g} degC, {r['sites']} sites")
        ax.set_xlabel("true dose at laser-off / target")
        ax.set_ylabel("shots")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", action="append", help="engine config(s) (default: paper_pid and model_based)")
    ap.add_argument("--sites", type=int, default=200, help="sites over the band (default 200)")
    ap.add_argument("--aim-c", type=float, default=55.0, help="aim, degC (default 55)")
    ap.add_argument("--duration-ms", type=float, default=100.0, help="the fixed-time shots' duration (default 100)")
    ap.add_argument("--noise-c", type=float, default=0.5, help="probe noise, degC (default 0.5)")
    ap.add_argument("--delay-us", type=float, default=150.0, help="the bridge's actuation delay (default 150)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--calibration-samples",
        type=int,
        action="append",
        help="run each config with [calibration] samples = N instead of its own (repeatable: one run per N; each"
        " 3 samples cost a millisecond of calibration before the laser fires); a dose-guided shot still calibrates"
        " on [dose] calibration_samples where the config sets it (the shipped ones: 210), unless"
        " --dose-calibration-samples 0",
    )
    ap.add_argument(
        "--dose-calibration-samples",
        type=int,
        action="append",
        help="run each config with [dose] calibration_samples = N (dose-guided shots only; 0: the calibration's own;"
        " repeatable: one run per N)",
    )
    ap.add_argument("--out", help="JSON file")
    ap.add_argument("--plot", help="PNG file: the true dose over the sites, fixed-time against dose-guided")
    args = ap.parse_args(argv)
    if args.sites < 1:
        ap.error("--sites must be >= 1")
    configs = args.config or [str(REPO / "config" / "paper_pid.toml"), str(REPO / "config" / "model_based.toml")]
    sites = paper_band_sites(args.sites, args.seed)
    results = []
    variants = [(n, None) for n in args.calibration_samples or [None]]
    if args.dose_calibration_samples:
        variants = [(n, d) for n, _ in variants for d in args.dose_calibration_samples]
    with tqdm(total=2 * len(sites) * len(configs) * len(variants), unit="shot", desc="dose", file=sys.stderr) as bar:
        for path in configs:
            for n, d in variants:
                cfg = core.LoadEngineConfigFile(path)
                label = Path(path).stem
                if n is not None:
                    cfg.calibration.samples = n
                    label += f" cal {n}"
                if d is not None:
                    cfg.dose.calibration_samples = d
                    label += f" dose cal {d}"
                cfg.Validate()
                results.append(run(cfg, label, sites, args, bar))
    print(
        f"\n{'config':<28} {'fixed: CV':>9} {'p1..p99 of mean':>16} | {'target':>8} {'guided: within 15 %':>20}"
        f" {'p1..p99 / target':>17} {'t_dose median, p99':>19} {'with cooling CV':>16}"
    )
    for r in results:
        f, g = r["fixed"], r["guided"]
        print(
            f"{r['config']:<28} {f['cv_pct']:8.1f}% {f['p1_rel']:7.2f}..{f['p99_rel']:<7.2f} | {r['target']:8.4f}"
            f" {g['within_goal_pct']:12.1f}% of {g['n']:<4} {g['ratio_p1']:7.3f}..{g['ratio_p99']:<8.3f}"
            f" {g['t_dose_ms_median']:8.1f}, {g['t_dose_ms_p99']:6.1f} ms"
            f" {f['with_cooling']['cv_pct']:6.1f} -> {g['with_cooling']['cv_pct']:.1f} %"
            + f"  calibration sd: the engine's {g['predicted_rel_sd_rms_pct']:.1f} %"
            f" (rms), seen {g['observed_rel_sd_pct']:.1f} %"
            + (f"  ({g['not_reached']} not reached)" if g["not_reached"] else "")
        )
    if args.out:
        Path(args.out).write_text(
            json.dumps([{k: v for k, v in r.items() if not k.startswith("_")} for r in results], indent=1)
        )
    if args.plot:
        plot(results, args.plot)
        print(f"figure: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
