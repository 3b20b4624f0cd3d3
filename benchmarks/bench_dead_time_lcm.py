#!/usr/bin/env python3
"""The controllers over LCM with a slower laser bridge: what the tissue saw, beside the simulation.

Engine and plant as two processes over LCM udpm (ttl=0, a random port), the plant with 0.5 degC OA noise
(the calibration's own error included, as on a bench), the shipped configs and supervisor limits, and
``retherm-plant --actuation-delay-us D`` for each D of ``--delays-us`` (default 0 150 400): the bridge applies
each command D later than it arrives, on top of the transport's own dead time. The plant publishes its exact
true temperature (``--publish-truth``): every shot is judged by the true peak over the aim (between the
control instants too), the true time to 99 % of the rise and the true T_ratio. Sites: fast ones at the hot
edge of the band and small rises (where an unplanned 0.4 ms was a large share of the rise), the paper's
three, the band's corners; aims 30 and 40 degC (``--quick``: fewer).

Beside each delay the lock-step simulation of the same shots with the dead time the engine measured (its
shot results' mean), 0.5 degC noise, 10 seeds: the simulation is the loop only when it has the loop's timing.
An independent witness (``retherm.witness``: a SCHED_FIFO sleeper process) records the host's stalls; a shot
is counted "in a stall" when the witness saw one during it. A shot a host stall faulted (OA timeout or step
gap: the engine turned the laser off) is repeated, up to 4 times, and counted. Prints tables and writes
``--json``; asserts nothing (docs/model_based.md quotes it).

    .venv/bin/python benchmarks/bench_dead_time_lcm.py [--delays-us 0 150 400] [--controllers model_based paper_pid]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import retherm._core as core
from retherm.processes import ProcessGroup
from retherm.simulation import PAPER_CASES
from retherm.synthesis import UncertaintySet
from retherm.transport import PLANT_TRUTH, EngineClient, free_lcm_url, is_host_stall_fault
from retherm.witness import HostWitness

ROOT = Path(__file__).resolve().parents[1]
NOISE_C = 0.5
START_C = 20.0
CONFIGS = {"model_based": "config/model_based.toml", "paper_pid": "config/paper_pid.toml"}


def sites(quick: bool):
    """(tau_ms, kappa) of the sites: the band's hot edge at fast sites first."""
    u = UncertaintySet.paper()
    fast = [(t, float(u.kappa_limits(t)[1])) for t in (7.27, 10.0, 15.0)]
    paper = [(t, k) for t, k, _ in PAPER_CASES]
    tc, kc = u.corners()
    corners = [(float(t), float(k)) for t, k in zip(tc[:4], kc[:4])]
    return fast if quick else fast + paper + corners


class TruthLog:
    """The plant's true temperature (plant_truth_t) as it came, on the client's LCM."""

    def __init__(self, client: EngineClient):
        from retherm.plant_truth_t import plant_truth_t

        self.rows: list[tuple[int, float, float]] = []  # (utime us, temperature, max since the previous)
        self._cls = plant_truth_t
        client.lc.subscribe(PLANT_TRUTH, self._on)

    def _on(self, _channel, data):
        m = self._cls.decode(data)
        self.rows.append((m.utime, m.temperature_c, m.max_temperature_c))

    def take(self) -> np.ndarray:
        out = np.array(self.rows, dtype=float).reshape(-1, 3)
        self.rows = []
        return out


def judge(truth: np.ndarray, res, aim: float) -> dict:
    """True figures of a shot from the plant's truth: the exact peak, t99 and T_ratio on the 1 kHz reports
    after loop start (the result's end minus its last trace time)."""
    rise = aim - START_C
    tr = res.trace
    end_us = res.utime
    t_end_ms = float(tr["t_ms"][-1]) if len(tr["t_ms"]) else 0.0
    start_us = end_us - t_end_ms * 1000.0
    rows = truth[(truth[:, 0] >= start_us - 500) & (truth[:, 0] <= end_us + 20000)]
    if not len(rows):
        return {"over_c": math.nan, "t99_ms": math.nan, "ratio_pct": math.nan}
    t_ms = (rows[:, 0] - start_us) * 1e-3
    hit = np.flatnonzero(rows[:, 1] - START_C >= 0.99 * rise)
    t99 = float(np.ceil(t_ms[hit[0]] - 0.5)) if hit.size else math.inf
    after = rows[(t_ms >= t99) & (rows[:, 0] <= end_us), 1] if hit.size else np.array([])
    return {
        "over_c": float(np.max(rows[:, 2]) - aim),
        "t99_ms": t99,
        "ratio_pct": float(np.mean(after) / aim * 100.0) if after.size else math.nan,
    }


def bound_ms(tau, kappa, aim, dead_time_us):
    frac = 0.99 * (aim - START_C) / (120.0 * kappa)
    return math.ceil(dead_time_us * 1e-3 - tau * math.log(1.0 - frac) - 1e-9) if frac < 1.0 else math.inf


def simulate(cfg, tau, kappa, aim, dead_time_us, seeds):
    """The lock-step simulation with the measured dead time (as an actuation delay): exact peak, t99, T_ratio."""
    o = core.ShotSimulationOptions()
    o.actuation_delay_us = max(0.0, dead_time_us)
    col = list(core.SHOT_BATCH_COLUMNS).index
    r = core.SimulateShotBatch(
        cfg, [tau] * seeds, [kappa] * seeds, [aim] * seeds, list(range(1, seeds + 1)), NOISE_C, 150.0, o
    )
    return r[:, col("peak_over_c")], r[:, col("t99_ms")], r[:, col("ratio_after_t99_pct")]


def run_delay(label, cfg_path, delay_us, site_list, aims, witness, url, logs):
    cfg = core.LoadEngineConfigFile(str(cfg_path))
    shots = []
    for i, (tau, kappa) in enumerate(site_list):
        with ProcessGroup(Path(logs) / f"{label}_{delay_us:g}_{i}") as group, EngineClient(url) as client:
            truth = TruthLog(client)
            group.start_engine(cfg_path, url)
            client.wait_for_status(5.0)
            extra = ["--actuation-delay-us", delay_us, "--publish-truth"]
            group.start_plant(tau, kappa, url, noise_c=NOISE_C, seed=i + 1, extra=extra)
            client.spin(0.4)
            for aim in aims:
                faults = 0
                for attempt in range(4):
                    t0 = time.monotonic()
                    truth.take()
                    res = client.shot(aim, 150.0, shot_id=1000 * i + 10 * int(aim) + attempt, timeout_s=5.0)
                    client.spin(0.03)
                    seen = witness.saw(t0 - 0.01, time.monotonic())
                    rows = truth.take()
                    client.reset()
                    client.spin(8 * tau * 1e-3)
                    if not is_host_stall_fault(res):
                        break
                    faults += 1
                fig = judge(rows, res, aim)
                shots.append(
                    {
                        "tau_ms": tau,
                        "kappa": kappa,
                        "aim_c": aim,
                        "outcome": res.outcome,
                        "fault": res.fault,
                        "controller": res.controller,
                        "stall_faults": faults,
                        "in_stall": bool(seen),
                        "longest_stall_us": max((s[1] for s in seen), default=0.0),
                        "peak_power_mw": res.peak_power_mw,
                        "dead_time_mean_us": res.dead_time["mean_us"],
                        "dead_time_p99_us": res.dead_time["p99_us"],
                        "planned_hi_us": res.dead_time["planned_hi_us"],
                        **fig,
                        "limit_c": 0.03 * (aim - START_C) + 0.3,
                        "bound_ms": bound_ms(tau, kappa, aim, res.dead_time["mean_us"]),
                    }
                )
    # the simulation of the same shots with the dead time this engine measured
    for s in shots:
        if math.isfinite(s["dead_time_mean_us"]):
            o, t, r = simulate(cfg, s["tau_ms"], s["kappa"], s["aim_c"], s["dead_time_mean_us"], 10)
            s["sim_over_c_max"], s["sim_t99_ms_median"] = float(np.max(o)), float(np.median(t))
    return shots


def summary(shots) -> dict:
    done = [s for s in shots if s["outcome"] == "DONE"]
    clean = [s for s in done if not s["in_stall"]]
    over = [s for s in done if s["over_c"] > s["limit_c"]]
    t99 = np.array([s["t99_ms"] for s in done], dtype=float)
    rule = np.array([s["t99_ms"] <= 1.3 * s["bound_ms"] + 2.0 for s in done])
    ratio = np.array([s["ratio_pct"] for s in done], dtype=float)
    return {
        "shots": len(shots),
        "done": len(done),
        "in_stall": len(done) - len(clean),
        "stall_fault_repeats": sum(s["stall_faults"] for s in shots),
        "controllers": sorted({s["controller"] for s in shots}),
        "dead_time_mean_us": float(np.nanmedian([s["dead_time_mean_us"] for s in shots])),
        "dead_time_p99_us": float(np.nanmax([s["dead_time_p99_us"] for s in shots])),
        "worst_over_c": max((s["over_c"] for s in done), default=math.nan),
        "worst_over_ratio": max((s["over_c"] / s["limit_c"] for s in done), default=math.nan),
        "worst_over_ratio_clean": max((s["over_c"] / s["limit_c"] for s in clean), default=math.nan),
        "over_limit": len(over),
        "over_limit_in_stall": sum(1 for s in over if s["in_stall"]),
        "worst_t99_ms": float(np.max(t99)) if t99.size else math.nan,
        "median_t99_ms": float(np.median(t99)) if t99.size else math.nan,
        "rule_share_pct": float(np.mean(rule) * 100.0) if rule.size else math.nan,
        "ratio_pct": [float(np.nanmin(ratio)), float(np.nanmax(ratio))] if ratio.size else [math.nan] * 2,
        "peak_power_mw": max((s["peak_power_mw"] for s in shots), default=0.0),
        "sim_worst_over_ratio": max((s.get("sim_over_c_max", math.nan) / s["limit_c"] for s in done), default=math.nan),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--delays-us", type=float, nargs="+", default=[0.0, 150.0, 400.0], help="bridge delays, us")
    ap.add_argument("--controllers", nargs="+", default=["model_based", "paper_pid"], choices=sorted(CONFIGS))
    ap.add_argument("--aims", type=float, nargs="+", default=[30.0, 40.0], help="aims, degC (default 30 40)")
    ap.add_argument("--quick", action="store_true", help="the three fast hot sites only")
    ap.add_argument("--json", type=Path, default=None, help="write every shot and the summaries here")
    args = ap.parse_args(argv)
    url = free_lcm_url("239.255.76.67")
    site_list = sites(args.quick)
    everything = {}
    with HostWitness() as witness, tempfile.TemporaryDirectory() as logs:
        print(f"witness: {'SCHED_FIFO' if witness.realtime else 'NOT real-time'}; sites {site_list}; aims {args.aims}")
        for label in args.controllers:
            for d in args.delays_us:
                t0 = time.monotonic()
                shots = run_delay(label, ROOT / CONFIGS[label], d, site_list, args.aims, witness, url, logs)
                everything[f"{label}@{d:g}"] = {"summary": summary(shots), "shots": shots}
                print(f"  {label} at {d:g} us: {len(shots)} shots in {time.monotonic() - t0:.0f} s", flush=True)
        stalls = len(witness.stalls)
    print(
        f"\nover LCM, plant noise {NOISE_C} degC (calibration included), true temperature from the plant;"
        f" the witness saw {stalls} host stalls (wake-ups > 0.5 ms late) in all"
    )
    print(
        f"  {'run':<18} {'shots':>5} {'DONE':>4} {'stall':>5} {'rep':>3} {'dead time mean/p99':>18}"
        f" {'worst over':>10} {'/limit':>6} {'clean':>6} {'>lim':>4} {'(stall)':>7} {'sim /lim':>8}"
        f" {'t99 worst/med':>13} {'rule %':>6} {'T_ratio %':>13} {'Pmax':>5}  controllers"
    )
    for name, e in everything.items():
        m = e["summary"]
        print(
            f"  {name:<18} {m['shots']:>5} {m['done']:>4} {m['in_stall']:>5} {m['stall_fault_repeats']:>3}"
            f" {m['dead_time_mean_us']:>9.0f}/{m['dead_time_p99_us']:<8.0f} {m['worst_over_c']:>10.2f}"
            f" {m['worst_over_ratio']:>6.2f} {m['worst_over_ratio_clean']:>6.2f} {m['over_limit']:>4}"
            f" {m['over_limit_in_stall']:>7} {m['sim_worst_over_ratio']:>8.2f}"
            f" {m['worst_t99_ms']:>6.0f}/{m['median_t99_ms']:<6.0f} {m['rule_share_pct']:>6.1f}"
            f" {m['ratio_pct'][0]:6.2f}-{m['ratio_pct'][1]:<6.2f} {m['peak_power_mw']:>5.1f}"
            f"  {', '.join(m['controllers'])}"
        )
    print(
        "  (stall: DONE shots during which the witness saw a host stall; rep: attempts repeated after a host-stall"
        " fault; clean: the worst over / limit of the shots without one; limit 3 % of the rise + 0.3 degC;"
        " sim: the simulation with the measured dead time, 10 seeds, worst; rule: t99 <= 1.3 bound + 2 ms)"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(everything, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
