#!/usr/bin/env python3
"""The spread of the paper PID's shots over LCM against the simulation: the basis of the process tests'
tolerances (tests/python/test_integration_lcm.py, test_campaign_lcm.py, test_probe_lock_lcm.py).

Engine and plant as two processes over LCM udpm (ttl=0, a random port), noise-free, the shipped
config/paper_pid.toml with the tests' relaxed OA timeout and step gap; the paper's three sites (Fig. 8),
SHOTS shots each. Every shot is compared on the measured temperature (t_rise, M) with SimulateShot of the
same site in lock-step and given the shot's own measured dead time (its mean, as an actuation delay), and
split by what the host-stall witness (retherm.witness, one SCHED_FIFO sleeper per CPU) saw during it.
Prints the table and writes JSON; asserts nothing.

    .venv/bin/python benchmarks/bench_lcm_spread.py [--shots 20] [--json out/bench_lcm_spread.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import retherm._core as core
from retherm.processes import ProcessGroup
from retherm.simulation import PAPER_CASES, simulate_shot
from retherm.transport import EngineClient, free_lcm_url
from retherm.witness import HostWitness

ROOT = Path(__file__).resolve().parents[1]
DURATION_MS = 150.0


def relaxed_config(d: Path) -> Path:
    text = (ROOT / "config" / "paper_pid.toml").read_text()
    text = text.replace("oa_timeout_ms = 2.0", "oa_timeout_ms = 20.0").replace(
        "step_gap_max_ms = 5.0", "expired_lease_is_fault = false\nstep_gap_max_ms = 50.0"
    )
    path = d / "paper_pid_relaxed.toml"
    path.write_text(text)
    return path


def sim_figures(cfg, tau, kappa, aim, dead_time_us: float) -> tuple[float, float]:
    opt = core.ShotSimulationOptions()
    opt.actuation_delay_us = dead_time_us
    m = simulate_shot(cfg, tau, kappa, aim, duration_ms=DURATION_MS, options=opt).engine_metrics
    return m.t_rise_ms, m.overshoot_pct


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shots", type=int, default=20, help="shots per site (default 20)")
    ap.add_argument("--json", type=Path, help="write the shots and the table here")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.shots < 1:
        ap.error("--shots must be at least 1")
    url = free_lcm_url("239.255.76.69")
    rows = []
    with tempfile.TemporaryDirectory() as tmp, HostWitness() as witness:
        d = Path(tmp)
        config = relaxed_config(d)
        cfg = core.LoadEngineConfigFile(str(config))
        for tau, kappa, aim in PAPER_CASES:
            lock_rise, lock_m = sim_figures(cfg, tau, kappa, aim, 0.0)
            with ProcessGroup(d / f"site_{tau}") as group, EngineClient(url) as client:
                group.start_engine(config, url, extra=["--status-hz", "50"])
                group.start_plant(tau, kappa, url)
                client.wait_for_status(5.0)
                client.spin(0.5)  # the dead time's first reports
                for k in range(args.shots):
                    time.sleep(8 * tau * 1e-3)
                    t0 = time.monotonic()
                    out = client.shot(aim, DURATION_MS)
                    t1 = time.monotonic()
                    seen = witness.saw(t0 - 0.01, t1)
                    if out.outcome != "DONE":
                        client.reset()
                    dt_us = float(out.dead_time.get("mean_us", float("nan")))
                    rise_dt, m_dt = sim_figures(cfg, tau, kappa, aim, dt_us) if np.isfinite(dt_us) else (np.nan,) * 2
                    rows.append(
                        {
                            "tau_ms": tau,
                            "kappa": kappa,
                            "aim_c": aim,
                            "outcome": out.outcome,
                            "stalls": len(seen),
                            "longest_stall_us": max((s[1] for s in seen), default=0.0),
                            "dead_time_mean_us": dt_us,
                            "d_rise_lockstep_ms": out.t_rise_ms - lock_rise,
                            "d_m_lockstep_pct": out.overshoot_pct - lock_m,
                            "d_rise_dead_time_ms": out.t_rise_ms - rise_dt,
                            "d_m_dead_time_pct": out.overshoot_pct - m_dt,
                        }
                    )
                    if not args.no_progress:
                        print(f"\rsite tau {tau}: shot {k + 1}/{args.shots}", end="", file=sys.stderr, flush=True)
                group.close()
            if not args.no_progress:
                print(file=sys.stderr)
    table = summarize(rows)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"shots": rows, "table": table}, indent=1))
    return 0


def summarize(rows: list[dict]) -> list[dict]:
    """Per site and witness class: shots, and mean / max |difference| in rise (ms) and M (points)."""
    out = []
    print(
        "site (tau, kappa, aim) | witness | shots | dead time mean us | rise vs lock-step mean / max |"
        " M vs lock-step mean / max | rise vs dead time mean / max | M vs dead time mean / max"
    )
    for key in sorted({(r["tau_ms"], r["kappa"], r["aim_c"]) for r in rows}, reverse=True):
        for quiet in (True, False):
            sel = [r for r in rows if (r["tau_ms"], r["kappa"], r["aim_c"]) == key and r["outcome"] == "DONE"]
            sel = [r for r in sel if (r["stalls"] == 0) == quiet]
            if not sel:
                continue

            def stat(name, sel=sel):
                v = np.array([r[name] for r in sel])
                return float(np.mean(v)), float(np.max(np.abs(v)))

            row = {
                "site": list(key),
                "witness": "no stall" if quiet else "stall seen",
                "shots": len(sel),
                "dead_time_mean_us": float(np.mean([r["dead_time_mean_us"] for r in sel])),
            }
            for name in ("d_rise_lockstep_ms", "d_m_lockstep_pct", "d_rise_dead_time_ms", "d_m_dead_time_pct"):
                row[name] = stat(name)
            out.append(row)
            print(
                f"{key[0]:g}, {key[1]:g}, {key[2]:g} | {row['witness']} | {row['shots']} |"
                f" {row['dead_time_mean_us']:.0f} | "
                + " | ".join(
                    f"{row[n][0]:+.3f} / {row[n][1]:.3f}"
                    for n in ("d_rise_lockstep_ms", "d_m_lockstep_pct", "d_rise_dead_time_ms", "d_m_dead_time_pct")
                )
            )
    return out


if __name__ == "__main__":
    sys.exit(main())
