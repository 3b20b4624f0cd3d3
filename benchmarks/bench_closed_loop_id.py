#!/usr/bin/env python3
"""What closed-loop data do to each identification structure.

The engine's own logs hold closed-loop shots: the power is what the
controller commanded from the noisy measurements, so it is correlated with
the past noise. This benchmark simulates many 200 ms shots through the
engine's own C++ code (``retherm._core.SimulateShot``: calibration, OA
averaging, controller, supervisor; the OA probe noisy from the first pulse),
with the paper's PID (config/paper_pid.toml) and with the model-based
controller (config/model_based.toml), on sites drawn across the paper's band
(retherm.paper: tau log-uniform in Table 1's range, kappa on Eq. 4's line
within its band, aims 30/40/50 degC in turn), turns every finished shot into
a data set exactly as the log reader does (``retherm.sysid.lcmlog.
dataset_from_trace``), identifies it with ARX, OE, ARMAX and BJ (default
orders) and prints, per controller, noise level and structure, the median
and 90th percentile of the |relative error| of tau and kappa against the
site's truth and the median signed error (bias), in percent.

The log reader takes the rise over the loop's first reading of the start
temperature (a shot result does not carry the calibration temperature);
``--start calibration`` takes it over the exact calibration temperature
instead (known here), to show what that convention costs, and
``--noise-free-calibration`` leaves the probe noise out of the OA
calibration (noisy from loop start on), to show what the calibrated scale
costs.

Usage::

    .venv/bin/python benchmarks/bench_closed_loop_id.py                  # 200 sites, noise 0.5 and 0 degC
    .venv/bin/python benchmarks/bench_closed_loop_id.py --sites 50 --noise-c 0.5 --json out/closed_loop.json

Nothing here is asserted; the figures are printed (and written as JSON with
``--json``). Exit status 0, or 2 for bad usage.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import retherm as rt
import retherm.sysid as sid
from retherm import paper
from retherm.sysid.lcmlog import dataset_from_trace
from retherm.transport import FAULT_NAMES
from tqdm.auto import tqdm

ROOT = Path(__file__).resolve().parents[1]
STRUCTURES = ("arx", "oe", "armax", "bj")
CONTROLLERS = {"pid": ROOT / "config/paper_pid.toml", "model_based": ROOT / "config/model_based.toml"}
LABELS = {"pid": "paper PID", "model_based": "model-based"}
AIMS_C = tuple(aim for _, _, aim in paper.FIG8_SITES)  # 30, 40, 50 degC
ROOM_C = 20.0


def sites(n: int, seed: int) -> list[tuple[float, float, float]]:
    """(tau_ms, kappa, aim_c) across the paper's band: tau log-uniform in
    Table 1's range, kappa = Eq. 4 +- its band, clipped to Table 1's range."""
    rng = np.random.default_rng(seed)
    lo, hi = paper.TAU_BAND_MS
    tau = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    c = paper.CORRELATION
    kappa = c["slope_c_per_mw_s"] * tau * 1e-3 + c["intercept_c_per_mw"] + rng.uniform(-1, 1, n) * c["band_c_per_mw"]
    kappa = np.clip(kappa, *paper.KAPPA_BAND_C_PER_MW)
    return [(float(t), float(k), AIMS_C[i % len(AIMS_C)]) for i, (t, k) in enumerate(zip(tau, kappa))]


def simulate(cfg, site, noise_c: float, seed: int, duration_ms: float, noise_free_calibration: bool = False):
    tau_ms, kappa, aim_c = site
    probe = rt.OaProbeParams()
    probe.grueneisen = cfg.calibration.grueneisen
    probe.noise_c = noise_c
    probe.seed = seed
    options = rt.ShotSimulationOptions()
    options.calibration_noise_free = noise_free_calibration
    r = rt.SimulateShot(
        cfg,
        rt.ThermalSiteParams(tau_ms, kappa, ROOM_C),
        probe,
        rt.ShotRequest(seed, aim_c, duration_ms, 0.0, ROOM_C),
        options,
    )
    return r.record


def stats(err: np.ndarray) -> dict:
    """Median and 90th percentile of |err| and the median signed error, in %."""
    if err.size == 0:
        return {"med": None, "p90": None, "bias": None, "max": None}
    return {
        "med": float(np.median(np.abs(err)) * 100),
        "p90": float(np.quantile(np.abs(err), 0.9) * 100),
        "bias": float(np.median(err) * 100),
        "max": float(np.max(np.abs(err)) * 100),
    }


def over_calibration_temperature(d, trace) -> None:
    """Make `d`'s rise one over the calibration temperature (ROOM_C) instead
    of the start temperature the log reader read from the loop's first samples."""
    temp = np.asarray(trace["temperature_c"], dtype=float)
    k0 = int(np.flatnonzero(np.asarray(trace["t_ms"]) == 0.0)[0])
    d.delta_t_c = temp[k0:] - ROOM_C


def run_case(
    name: str,
    cfg,
    noise_c: float,
    site_list,
    seed: int,
    duration_ms: float,
    progress: bool,
    start: str = "first-sample",
    noise_free_calibration: bool = False,
) -> dict:
    datasets, skipped = [], Counter()
    label = f"{LABELS[name]}, noise {noise_c:g} degC"
    for i, site in enumerate(tqdm(site_list, desc=f"simulate ({label})", unit="shot", disable=not progress)):
        rec = simulate(cfg, site, noise_c, seed * 100003 + i + 1, duration_ms, noise_free_calibration)
        if rec.fault != rt.Fault.kNone:  # as the log reader: only finished shots become data sets
            skipped[f"fault:{FAULT_NAMES.get(int(rec.fault), str(rec.fault))}"] += 1
            continue
        d = dataset_from_trace(rec.trace, f"site{i:04d}", metadata={"tau_ms": site[0], "kappa": site[1]})
        if start == "calibration":
            over_calibration_temperature(d, rec.trace)
        datasets.append(d)
    t0 = time.perf_counter()
    res = sid.identify_many(datasets, STRUCTURES, "bj", progress=progress)
    fit_s = time.perf_counter() - t0
    truth = {d.name: d.metadata for d in datasets}
    out = {
        "controller": name,
        "noise_c": noise_c,
        "shots": len(site_list),
        "datasets": len(datasets),
        "skipped": dict(skipped),
        "identify_s": fit_s,
        "structures": {},
    }
    for st in STRUCTURES:
        models = [(s.models[st], truth[s.name]) for s in res.sets if st in s.models]
        e_tau = np.array([m.tau_ms / t["tau_ms"] - 1 for m, t in models])
        e_kappa = np.array([m.kappa / t["kappa"] - 1 for m, t in models])
        finite = np.isfinite(e_tau) & np.isfinite(e_kappa)
        out["structures"][st] = {
            "models": len(models),
            "failed": len(datasets) - len(models),
            "flagged": sum(1 for m, _ in models if m.flags),
            "undefined": int((~finite).sum()),
            "tau": stats(e_tau[finite]),
            "kappa": stats(e_kappa[finite]),
        }
    return out


def table(cases: list[dict]) -> str:
    def f(v, signed=False):
        return "-" if v is None else (f"{v:+.2f}" if signed else f"{v:.2f}")

    lines = [
        "| controller | noise degC | structure | sets | tau med | tau p90 | tau bias | kappa med | kappa p90 |"
        " kappa bias | flagged |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        for st, s in c["structures"].items():
            t, k = s["tau"], s["kappa"]
            cells = [
                LABELS[c["controller"]],
                f"{c['noise_c']:g}",
                st.upper(),
                str(s["models"]),
                f(t["med"]),
                f(t["p90"]),
                f(t["bias"], True),
                f(k["med"]),
                f(k["p90"]),
                f(k["bias"], True),
                str(s["flagged"]),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    ap.add_argument("--sites", type=int, default=200, help="sites (one shot each) per case (default 200)")
    ap.add_argument(
        "--noise-c",
        type=float,
        nargs="+",
        default=[0.5, 0.0],
        help="OA probe noise levels, degC (default 0.5 0: the second is the noise-free reference)",
    )
    ap.add_argument(
        "--controllers",
        nargs="+",
        choices=list(CONTROLLERS),
        default=list(CONTROLLERS),
        help="pid (config/paper_pid.toml) and/or model_based (config/model_based.toml); default both",
    )
    ap.add_argument("--duration-ms", type=float, default=200.0, help="closed-loop time of a shot (default 200)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the sites and of the probe noise (default 1)")
    ap.add_argument(
        "--start",
        choices=("first-sample", "calibration"),
        default="first-sample",
        help="the rise over the start temperature as the log reader reads it (default), or over the"
        " exact calibration temperature",
    )
    ap.add_argument(
        "--noise-free-calibration",
        action="store_true",
        help="no probe noise during the OA calibration (noisy from loop start on)",
    )
    ap.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)
    if args.sites < 1:
        ap.error("--sites must be at least 1")
    if any(n < 0 for n in args.noise_c):
        ap.error("--noise-c must be >= 0")

    site_list = sites(args.sites, args.seed)
    cases = []
    for name in args.controllers:
        cfg = rt.LoadEngineConfigFile(str(CONTROLLERS[name]))
        for noise in args.noise_c:
            cases.append(
                run_case(
                    name,
                    cfg,
                    noise,
                    site_list,
                    args.seed,
                    args.duration_ms,
                    not args.no_progress,
                    args.start,
                    args.noise_free_calibration,
                )
            )
    command = "python benchmarks/bench_closed_loop_id.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"\n{command.strip()}")
    print(
        f"{args.sites} sites (tau {paper.TAU_BAND_MS[0]}-{paper.TAU_BAND_MS[1]} ms log-uniform, kappa on Eq. 4"
        f" +- {paper.CORRELATION['band_c_per_mw']}), one {args.duration_ms:g} ms shot each, aims {AIMS_C} degC;"
        f" rise over the {'calibration temperature' if args.start == 'calibration' else 'first reading'};"
        f" calibration {'noise-free' if args.noise_free_calibration else 'noisy'};"
        f" |relative error| % against the truth: median, 90th percentile, median signed (bias)\n"
    )
    print(table(cases))
    for c in cases:
        skipped = ", ".join(f"{k} {v}" for k, v in sorted(c["skipped"].items())) or "none"
        worst = [(s["tau"]["max"], s["kappa"]["max"]) for s in c["structures"].values() if s["tau"]["max"] is not None]
        print(
            f"\n{LABELS[c['controller']]}, noise {c['noise_c']:g} degC: {c['datasets']} of {c['shots']} shots"
            f" finished (skipped: {skipped}); identification {c['identify_s']:.1f} s; largest |error| of any"
            f" structure: tau {max(w[0] for w in worst):.2g} %, kappa {max(w[1] for w in worst):.2g} %",
            end="",
        )
    print()
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "command": command.strip(),
                    "start": args.start,
                    "noise_free_calibration": args.noise_free_calibration,
                    "cases": cases,
                },
                indent=1,
            )
        )
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
