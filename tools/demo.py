#!/usr/bin/env python3
"""The main job, for now: the paper's PID heats three simulated retinal sites.

Launches the engine and, for each of the paper's three cases (Fig. 8: tau 22,
20, 15 ms; kappa 0.837, 0.553, 0.416 degC/mW; aims 30, 40, 50 degC), a plant
process over LCM (udpm, ttl=0); sends the shot, and prints its metrics beside
the same shot simulated through the bindings and beside the paper's figures.
Writes the traces (CSV) and a PNG like the paper's Fig. 8 to --out.

Exit status: 0 all shots DONE, 1 a shot failed or a process died, 2 bad usage.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from retherm.metrics import shot_metrics  # noqa: E402
from retherm.processes import REPO, ProcessGroup  # noqa: E402
from retherm.simulation import PAPER_CASES, simulate_shot  # noqa: E402
from retherm.trace_io import write_trace_csv  # noqa: E402
from retherm.transport import DEFAULT_LCM_URL, EngineClient, TransportError  # noqa: E402
from tqdm import tqdm  # noqa: E402

# Paper, Table 2 (experiments, mean +- std over all aims).
PAPER_TABLE2 = {"t_rise_ms": (31.82, 6.71), "t_ratio_pct": (102.17, 0.90), "overshoot_pct": (9.41, 2.69),
                "m_fit_pct": (5.32, 1.88)}


def fmt(v: float, w: int = 7) -> str:
    return f"{v:{w}.2f}" if math.isfinite(v) else " " * (w - 3) + "n/a"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(REPO / "config" / "paper_pid.toml"), help="engine config")
    ap.add_argument("--out", default=str(REPO / "out" / "demo"), help="output directory (default out/demo)")
    ap.add_argument("--duration-ms", type=float, default=200.0, help="closed-loop time per shot (default 200)")
    ap.add_argument("--noise-c", type=float, default=0.0, help="OA noise of the plant, degC (default 0)")
    ap.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help=f"LCM URL (default {DEFAULT_LCM_URL})")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    import retherm

    config = retherm.LoadEngineConfigFile(args.config)
    rows, traces, notes = [], [], []
    with ProcessGroup(out / "logs") as group:
        group.start_engine(args.config, args.lcm_url)
        client = EngineClient(args.lcm_url)
        try:
            client.wait_for_status(5.0)
        except TransportError as e:
            print(f"demo: {e}; see {out / 'logs' / 'engine.log'}", file=sys.stderr)
            return 1
        for i, (tau, kappa, aim) in enumerate(tqdm(PAPER_CASES, desc="shots over LCM", unit="shot")):
            plant = group.start_plant(tau, kappa, args.lcm_url, noise_c=args.noise_c, seed=i + 1,
                                      name=f"plant{i + 1}")
            time.sleep(0.2)  # the probe is firing
            for attempt in range(3):
                try:
                    res = client.shot(aim, args.duration_ms, shot_id=10 * (i + 1) + attempt, timeout_s=5.0)
                except TransportError as e:
                    print(f"demo: {e}", file=sys.stderr)
                    return 1
                client.reset()
                if res.outcome == "DONE" or res.fault != "oa_timeout":
                    break
                # A host stall silenced the probe for > 2 ms: the engine rightly
                # stopped the shot. Say so, let the site cool, and treat it again.
                notes.append(f"shot at {aim:.0f} degC, attempt {attempt + 1}: FAULT ({res.reason}); repeated")
                time.sleep(0.5)
            group.stop(plant)
            lcm_m = shot_metrics(res.trace["t_ms"], res.trace["temperature_c"], aim)
            sim = simulate_shot(config, tau, kappa, aim, args.duration_ms)
            write_trace_csv(out / f"shot_{int(aim)}c_lcm.csv", res.trace)
            rows.append((tau, kappa, aim, res, lcm_m, sim))
            traces.append((aim, res.trace, sim))
            if res.outcome != "DONE":
                print(f"demo: shot at {aim} degC ended {res.outcome}: {res.reason}", file=sys.stderr)
                return 1
        status = client.wait_for_status(2.0)

    print()
    print("The paper's PID on the paper's three simulated sites (Fig. 8), shots of "
          f"{args.duration_ms:.0f} ms, noise {args.noise_c} degC")
    print(f"{'site':>22} | {'over LCM (two processes)':^32} | {'simulated, same engine code':^32} |"
          f" {'FACTS.md reproduction':^21}")
    print(f"{'tau ms  kappa  aim':>22} | {'rise':>7} {'M %':>7} {'Mfit %':>7} {'Tr %':>7} |"
          f" {'rise':>7} {'M %':>7} {'rise*':>7} {'M* %':>7} | {'rise*':>6} {'M* %':>6} {'Tr %':>6}")
    facts = {30.0: (27.8, 4.9, 100.3), 40.0: (31.3, 7.6, 100.5), 50.0: (34.1, 6.0, 100.4)}
    for tau, kappa, aim, res, lcm_m, sim in rows:
        em, tm = sim.engine_metrics, sim.true_metrics
        f = facts[aim]
        print(f"{tau:6.0f} {kappa:6.3f} {aim:6.0f}    | {fmt(res.t_rise_ms)} {fmt(res.overshoot_pct)}"
              f" {fmt(lcm_m.m_fit_pct)} {fmt(res.t_ratio_pct)} | {fmt(em.t_rise_ms)} {fmt(em.overshoot_pct)}"
              f" {fmt(tm.t_rise_ms)} {fmt(tm.overshoot_pct)} | {f[0]:6.1f} {f[1]:6.1f} {f[2]:6.1f}")
    mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
    print(f"{'mean over the three':>22} | {fmt(mean([r[3].t_rise_ms for r in rows]))}"
          f" {fmt(mean([r[3].overshoot_pct for r in rows]))} {fmt(mean([r[4].m_fit_pct for r in rows]))}"
          f" {fmt(mean([r[3].t_ratio_pct for r in rows]))} |")
    p = PAPER_TABLE2
    print(f"{'paper, Table 2 (exp.)':>22} | {p['t_rise_ms'][0]:7.2f} {p['overshoot_pct'][0]:7.2f}"
          f" {p['m_fit_pct'][0]:7.2f} {p['t_ratio_pct'][0]:7.2f} |  (122 ex-vivo experiments, 30-50 degC)")
    print("rise/M: of the measured (3-sample mean OA) temperature, as the engine reports them;"
          " * : of the true site temperature.")
    print(f"engine loop: {status.cycles} cycles, wake-up latency p50 {status.latency_p50_us:.0f} us,"
          f" p99 {status.latency_p99_us:.0f} us, max {status.latency_max_us:.0f} us, {status.overruns} missed"
          f" periods, real-time {'yes' if status.realtime else 'NO'}; OA samples {status.oa_samples},"
          f" lost {status.oa_lost}")

    for n in notes:
        print(f"note: {n}")

    fig, (ax_t, ax_p) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    colors = {30.0: "tab:orange", 40.0: "tab:red", 50.0: "darkred"}
    pcolors = {30.0: "yellowgreen", 40.0: "tab:green", 50.0: "darkgreen"}
    for aim, tr, sim in traces:
        ax_t.plot(tr["t_ms"], tr["temperature_c"], color=colors[aim], lw=1.6, label=f"T_aim {aim:.0f} degC (LCM)")
        ax_t.plot(sim.t_ms, sim.measured_temperature_c, color="gray", ls="--", lw=1.0)
        ax_t.axhline(aim, color=colors[aim], ls=":", lw=0.8)
        ax_p.plot(tr["t_ms"], tr["power_mw"], color=pcolors[aim], lw=1.6, label=f"P_L for {aim:.0f} degC")
        ax_p.plot(sim.t_ms, sim.power_mw, color="gray", ls="--", lw=1.0)
    ax_t.plot([], [], color="gray", ls="--", label="simulation (bindings)")
    ax_t.set_ylabel("T [degC]")
    ax_t.legend(loc="lower right", fontsize=8)
    ax_t.set_title("Paper's PID, engine and plant over LCM (cf. paper Fig. 8)")
    ax_p.axhline(config.limits.power_max_mw, color="k", ls=":", lw=0.8, label="P_lim")
    ax_p.set_ylabel("P_L [mW]")
    ax_p.set_xlabel("t from loop start [ms]")
    ax_p.legend(loc="upper right", fontsize=8)
    ax_t.set_xlim(-5, args.duration_ms)
    fig.tight_layout()
    png = out / "fig8_paper_pid.png"
    fig.savefig(png, dpi=110)
    print(f"wrote {png} and the traces shot_*_lcm.csv in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
