#!/usr/bin/env python3
"""The four controllers side by side over the whole band, with noise, through the
engine's own code (``retherm._core.SimulateShotBatch``): the paper's PID, the
synthesised H-infinity PID, the time-domain design, and the model-based
controller, on the same sites, aims, noise seeds and options.

Sites: a 41 log-tau x 7 kappa grid of the band plus 200 random sites (seeded),
aims 30, 35, 40, 45, 50 degC, 10 noise seeds per site and aim, OA noise
0.5 degC std on every 3 kHz sample, 120 mW, 200 ms shots. By default the
calibration is noise-free (noise from loop start on); ``--noisy-calibration``
adds the calibration's own error. Time to aim (t99) = first control instant at
which the true rise reaches 99 % of the aim rise; a site's bound = the same with
120 mW from loop start (first-order site, exact at the control instants).

Cases (``--case``, several allowed, or ``all``):

* ``nominal``: as above (goal: t99 <= 20 ms and <= 1.3 bound + 2 ms on every
  site, peak over the aim <= 3 % of the rise + 0.3 degC, T_ratio 100 +- 1 %);
* ``slow_mode``: a second thermal mode with 20 % of the gain at 10x tau;
* ``aom_plus`` / ``aom_minus``: delivered power 10 % above / below the command;
* ``drift_plus`` / ``drift_minus``: kappa drifts by +-20 % over the shot;
* ``noise1``: OA noise 1.0 degC;
* ``outside``: sites 20 % outside the band (kappa 1.2 x the upper and 0.8 x the
  lower edge at every grid tau, and tau 0.8 x tau_min and 1.2 x tau_max).

For the robustness cases the goal is peak over <= 5 % + 0.5 degC, T_ratio
100 +- 2 %, t99 <= 30 ms (outside the band: the fallback as designed). Prints
tables and writes figures to ``--plots``; asserts nothing (docs/model_based.md
quotes its output).

The loop's timing (``--dead-time-us``, several allowed: each case is run at
each): the command of a step reaches the site that long after the step's
newest sample (the laser bridge's actuation delay; the engine measures it from
the bridge's reports and the model-based controller plans with it), plus
``--jitter-us`` drawn per command and per sample. The standard cases are 0,
150 and 400 us. The bound is then the time to 99 % with 120 mW from the dead
time on, and the peak over the aim the exact one, between the control instants
too.

    .venv/bin/python benchmarks/bench_controllers.py --case all --plots out/bench_controllers
    .venv/bin/python benchmarks/bench_controllers.py --case nominal --dead-time-us 0 150 400
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import retherm._core as core
from retherm.synthesis import UncertaintySet

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = (
    ("paper PID", "config/paper_pid.toml"),
    ("H-inf PID", "config/controller.toml"),
    ("time PID", "config/controller_time.toml"),
    ("model-based", "config/model_based.toml"),
)
CASES = ("nominal", "slow_mode", "aom_plus", "aom_minus", "drift_plus", "drift_minus", "noise1", "outside")
AIMS = (30.0, 35.0, 40.0, 45.0, 50.0)
P_MAX_MW = 120.0
START_C = 20.0


def band_sites(uset: UncertaintySet, n_tau: int, n_kappa: int, n_random: int, seed: int = 0):
    """Grid of the band plus random sites (log-uniform tau, uniform band offset)."""
    tau, kappa = uset.grid(n_tau, n_kappa)
    rng = np.random.default_rng(seed)
    rt = np.exp(rng.uniform(np.log(uset.tau_min_ms), np.log(uset.tau_max_ms), n_random))
    rk = uset.kappa(rt, rng.uniform(0.0, 1.0, n_random))
    return np.r_[tau, rt], np.r_[kappa, rk]


def outside_sites(uset: UncertaintySet, n_tau: int, n_kappa: int):
    """Sites 20 % outside the band on each side."""
    tau = np.geomspace(uset.tau_min_ms, uset.tau_max_ms, n_tau)
    lo, hi = uset.kappa_limits(tau)
    s = np.linspace(0.0, 1.0, n_kappa)
    t_ends = np.r_[np.full(n_kappa, 0.8 * uset.tau_min_ms), np.full(n_kappa, 1.2 * uset.tau_max_ms)]
    k_ends = np.r_[uset.kappa(np.full(n_kappa, uset.tau_min_ms), s), uset.kappa(np.full(n_kappa, uset.tau_max_ms), s)]
    return np.r_[tau, tau, t_ends], np.r_[1.2 * hi, 0.8 * lo, k_ends]


def bound_ms(tau_ms, kappa, rise_c, p_max_mw: float = P_MAX_MW, dead_time_us: float = 0.0):
    """First control instant at which 120 mW from loop start (reaching the site `dead_time_us` later) covers
    99 % of the rise."""
    frac = 0.99 * np.asarray(rise_c) / (p_max_mw * np.asarray(kappa))
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.ceil(dead_time_us * 1e-3 - np.asarray(tau_ms) * np.log(1.0 - frac) - 1e-9)
    return np.where(frac < 1.0, k, np.inf)


def case_options(case: str, noisy_calibration: bool, dead_time_us: float = 0.0, jitter_us: float = 0.0):
    """(ShotSimulationOptions, noise_c) of a case, with the loop's actuation delay and jitter."""
    o = core.ShotSimulationOptions()
    o.calibration_noise_free = not noisy_calibration
    o.actuation_delay_us, o.actuation_jitter_us, o.sample_jitter_us = dead_time_us, jitter_us, jitter_us
    noise = 0.5
    if case == "slow_mode":
        o.slow_mode_fraction, o.slow_mode_tau_factor = 0.2, 10.0
    elif case == "aom_plus":
        o.power_scale = 1.1
    elif case == "aom_minus":
        o.power_scale = 0.9
    elif case == "drift_plus":
        o.kappa_drift_rel = 0.2
    elif case == "drift_minus":
        o.kappa_drift_rel = -0.2
    elif case == "noise1":
        noise = 1.0
    return o, noise


def run_case(case, configs, uset, args, dead_time_us: float = 0.0):
    """Rows of every controller on the case's shots at one dead time; returns dict label -> figures."""
    if case == "outside":
        tau, kappa = outside_sites(uset, args.n_tau, args.n_kappa)
    else:
        tau, kappa = band_sites(uset, args.n_tau, args.n_kappa, args.random_sites)
    n_site = len(tau)
    tt = np.repeat(tau, len(AIMS) * args.seeds)
    kk = np.repeat(kappa, len(AIMS) * args.seeds)
    aa = np.tile(np.repeat(np.asarray(AIMS), args.seeds), n_site)
    # A noise seed of its own per shot: with seeds 1..10 at every site, the same ten noise sequences ran
    # everywhere and an unlucky one showed at many sites at once (or nowhere); these are independent.
    ss = (np.arange(len(tt)) + 1 + args.seed_base).astype(np.uint64)
    opt, noise = case_options(case, args.noisy_calibration, dead_time_us, args.jitter_us)
    rise = aa - START_C
    bound = bound_ms(tt, kk, rise, dead_time_us=dead_time_us + args.jitter_us / 2)  # the mean dead time
    out = {}
    for label, cfg in configs:
        t0 = time.perf_counter()
        r = core.SimulateShotBatch(cfg, tt, kk, aa, ss.tolist(), noise, args.duration_ms, opt)
        col = list(core.SHOT_BATCH_COLUMNS).index
        t99 = r[:, col("t99_ms")]
        over = r[:, col("peak_over_c")]
        ratio = r[:, col("ratio_after_t99_pct")]
        over_lim = (0.03 * rise + 0.3) if case == "nominal" else (0.05 * rise + 0.5)
        slack = t99 - (1.3 * bound + 2.0)
        used = r[:, col("controller_used")]
        fin = np.isfinite(t99)
        i_t = int(np.argmax(np.where(fin, t99, np.inf)))
        i_o = int(np.argmax(over / over_lim))
        f = {
            "shots": len(tt),
            "sites": n_site,
            "seconds": time.perf_counter() - t0,
            "worst_t99_ms": float(np.max(t99)),
            "never": int(np.sum(~fin)),
            "worst_t99_at": [float(tt[i_t]), float(kk[i_t]), float(aa[i_t])],
            "median_t99_ms": float(np.median(t99[fin])) if fin.any() else math.inf,
            "over_bound_rule": int(np.sum(~(slack <= 0))),
            "worst_slack_ms": float(np.max(np.where(fin, slack, np.inf))),
            "worst_over_c": float(np.max(over)),
            "worst_over_pct_rise": float(np.max(over / rise * 100.0)),
            "worst_over_ratio": float(np.max(over / over_lim)),
            "over_violations": int(np.sum(over > over_lim)),
            "worst_over_at": [float(tt[i_o]), float(kk[i_o]), float(aa[i_o])],
            "ratio_pct": [float(np.nanmin(ratio)), float(np.nanmax(ratio))] if fin.any() else [math.nan] * 2,
            "worst_M_pct": float(np.max(r[:, col("overshoot_pct")])),
            "above_limit": int(np.sum(r[:, col("above_limit")])),
            "faults": int(np.sum(r[:, col("fault")] != 0)),
            "fallbacks": int(np.sum(used == int(core.ControllerUsed.kModelBasedThenPid))),
            "pid_dead_time": int(np.sum(used == int(core.ControllerUsed.kPidDeadTime))),
            "peak_power_mw": float(np.max(r[:, col("peak_power_mw")])),
            "dead_time_us": dead_time_us,
            "dead_time_mean_us": float(np.nanmean(r[:, col("dead_time_mean_us")])),
            "rule_share_pct": float(np.mean(slack <= 0) * 100.0),
        }
        # site by site for the figure: worst over seeds and aims of t99 / bound
        f["_site_t99"] = t99.reshape(n_site, len(AIMS), args.seeds).max(axis=2)
        f["_site_bound"] = bound.reshape(n_site, len(AIMS), args.seeds)[:, :, 0]
        out[label] = f
    return out


# The paper's Table 2 (122 experiments, mean over all aims): t_rise ms, M %, M_fit %, T_ratio %.
PAPER_TABLE2 = (31.82, 9.41, 5.32, 102.17)


def paper_sites(configs, args):
    """The paper's three simulated sites (Fig. 8): the engine's metrics (measured temperature), mean over seeds."""
    from retherm.metrics import shot_metrics
    from retherm.simulation import PAPER_CASES, simulate_shot

    opt, noise = case_options("nominal", args.noisy_calibration)
    print(
        f"\n== the paper's three sites (Fig. 8), OA noise {noise} degC, mean of {args.seeds} seeds, measured"
        f" temperature as the engine reports it (paper, Table 2: t_rise {PAPER_TABLE2[0]} ms, M"
        f" {PAPER_TABLE2[1]} %, M_fit {PAPER_TABLE2[2]} %, T_ratio {PAPER_TABLE2[3]} %)"
    )
    print(f"  {'controller':<12} " + " ".join(f"{f'{t:g} ms, {k:g}, {a:.0f} degC':>34}" for t, k, a in PAPER_CASES))
    print(f"  {'':<12} " + " ".join(f"{'t_rise   M %  M_fit %  T_ratio %':>34}" for _ in PAPER_CASES))
    for label, cfg in configs:
        cells = []
        for tau, kappa, aim in PAPER_CASES:
            v = []
            for seed in range(1, args.seeds + 1):
                shot = simulate_shot(cfg, tau, kappa, aim, args.duration_ms, noise_c=noise, seed=seed, options=opt)
                m = shot.engine_metrics
                ctl = shot.state == int(core.EngineState.kControlling)
                fit = shot_metrics(shot.t_ms[ctl], shot.measured_temperature_c[ctl], aim).m_fit_pct
                v.append((m.t_rise_ms, m.overshoot_pct, fit, m.t_ratio_pct))
            mean = np.nanmean(np.asarray(v, float), axis=0)
            cells.append(f"{mean[0]:7.2f} {mean[1]:6.2f} {mean[2]:7.2f} {mean[3]:10.2f}")
        print(f"  {label:<12} " + " ".join(f"{c:>34}" for c in cells))


def fmt(v, w=7, p=1):
    return f"{v:{w}.{p}f}" if math.isfinite(v) else f"{'inf':>{w}}"


def print_table(case, res, args, dead_time_us: float = 0.0):
    goal = (
        "goal: t99 <= 20 ms and <= 1.3 bound + 2 ms; over <= 3 % rise + 0.3 degC; T_ratio 100 +- 1 %"
        if case == "nominal"
        else "goal: t99 <= 30 ms; over <= 5 % rise + 0.5 degC; T_ratio 100 +- 2 %"
    )
    first = next(iter(res.values()))
    print(
        f"\n== {case}, dead time {dead_time_us:g} us (+ up to {args.jitter_us:g} jitter; measured mean"
        f" {first['dead_time_mean_us']:.0f} us): {first['shots']} shots ({first['sites']} sites x {len(AIMS)} aims x"
        f" {args.seeds} seeds), calibration {'noisy' if args.noisy_calibration else 'noise-free'}; {goal}"
    )
    print(
        f"  {'controller':<12} {'worst t99':>9} {'median':>6} {'never':>5} {'>1.3b+2':>7} {'ok %':>5} {'slack':>6}"
        f" {'over degC':>9} {'%rise':>6} {'/limit':>6} {'viol':>5} {'T_ratio %':>13} {'M %':>6}"
        f" {'>Pmax':>5} {'fault':>5} {'fallbk':>6} {'s':>5}"
    )
    for label, f in res.items():
        print(
            f"  {label:<12} {fmt(f['worst_t99_ms'], 9)} {fmt(f['median_t99_ms'], 6)} {f['never']:>5}"
            f" {f['over_bound_rule']:>7} {f['rule_share_pct']:5.1f} {fmt(f['worst_slack_ms'], 6)}"
            f" {fmt(f['worst_over_c'], 9, 2)}"
            f" {fmt(f['worst_over_pct_rise'], 6)} {fmt(f['worst_over_ratio'], 6, 2)} {f['over_violations']:>5}"
            f" {f['ratio_pct'][0]:6.2f}-{f['ratio_pct'][1]:<6.2f} {fmt(f['worst_M_pct'], 6)}"
            f" {f['above_limit']:>5} {f['faults']:>5} {f['fallbacks'] + f['pid_dead_time']:>6} {f['seconds']:5.1f}"
        )
    for label, f in res.items():
        print(
            f"  {label:<12} worst t99 at (tau {f['worst_t99_at'][0]:.2f} ms, kappa {f['worst_t99_at'][1]:.3f},"
            f" {f['worst_t99_at'][2]:.0f} degC); worst over at (tau {f['worst_over_at'][0]:.2f} ms, kappa"
            f" {f['worst_over_at'][1]:.3f}, {f['worst_over_at'][2]:.0f} degC)"
        )


def plot_case(case, res, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(res), figsize=(4.2 * len(res), 4.2), sharex=True, sharey=True)
    for ax, (label, f) in zip(np.atleast_1d(axes), res.items()):
        b = f["_site_bound"].ravel()
        t = f["_site_t99"].ravel()
        t_plot = np.where(np.isfinite(t), t, 200.0)
        ax.scatter(
            b,
            t_plot,
            s=4,
            alpha=0.5,
            c=np.repeat(np.arange(len(AIMS)), 1)[None, :].repeat(len(f["_site_bound"]), 0).ravel(),
            cmap="viridis",
        )
        xs = np.linspace(0, max(15.0, np.nanmax(b[np.isfinite(b)]) + 1), 10)
        ax.plot(xs, xs, "k-", lw=0.8, label="bound")
        ax.plot(xs, 1.3 * xs + 2, "r--", lw=0.8, label="1.3 bound + 2 ms")
        ax.axhline(20.0, color="gray", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("site's bound (120 mW from loop start) [ms]")
    np.atleast_1d(axes)[0].set_ylabel("time to 99 % of the rise, worst of the seeds [ms] (200 = never)")
    np.atleast_1d(axes)[0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"time to aim against each site's bound, site by site ({case}; colour = aim 30..50 degC)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", nargs="+", default=["nominal"], choices=(*CASES, "all"))
    ap.add_argument("--seeds", type=int, default=10, help="noise realisations per site and aim (default 10)")
    ap.add_argument("--seed-base", type=int, default=0, help="offset of the shots' noise seeds (default 0)")
    ap.add_argument("--random-sites", type=int, default=200)
    ap.add_argument("--n-tau", type=int, default=41)
    ap.add_argument("--n-kappa", type=int, default=7)
    ap.add_argument("--duration-ms", type=float, default=200.0)
    ap.add_argument(
        "--noisy-calibration",
        action="store_true",
        help="noise on the calibration samples too (the calibration's own error included)",
    )
    ap.add_argument(
        "--dead-time-us",
        type=float,
        nargs="+",
        default=[0.0],
        help="actuation delay(s), us: each case is run at each (standard: 0 150 400; default 0, lock-step)",
    )
    ap.add_argument(
        "--jitter-us", type=float, default=0.0, help="plus a delay uniform on [0, this] per command and per sample"
    )
    ap.add_argument("--controllers", nargs="+", default=None, help="subset of the labels (default all four)")
    ap.add_argument("--plots", type=Path, default=None, help="directory for the figures")
    ap.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    args = ap.parse_args(argv)
    cases = CASES if "all" in args.case else args.case
    configs = [
        (label, core.LoadEngineConfigFile(str(ROOT / path)))
        for label, path in CONTROLLERS
        if args.controllers is None or label in args.controllers
    ]
    uset = UncertaintySet.paper()
    print(f"band: {uset.describe()}; controllers: " + ", ".join(f"{lbl} ({p})" for lbl, p in CONTROLLERS))
    everything = {}
    if "nominal" in cases:
        paper_sites(configs, args)
    for case in cases:
        for d in args.dead_time_us:
            res = run_case(case, configs, uset, args, d)
            print_table(case, res, args, d)
            name = case if d == 0.0 and args.jitter_us == 0.0 else f"{case}_{d:g}us"
            if args.plots is not None:
                args.plots.mkdir(parents=True, exist_ok=True)
                plot_case(name, res, args.plots / f"t99_vs_bound_{name}.png")
            everything[name] = {lbl: {k: v for k, v in f.items() if not k.startswith("_")} for lbl, f in res.items()}
            sys.stdout.flush()
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(everything, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
