#!/usr/bin/env python3
"""Benchmark of retherm.sysid: time and accuracy on the synthetic population.

Generates ``--sets`` synthetic data sets (``retherm.sysid.synthetic``, the
same as ``tools/gen_data.py``), identifies all of them with ARX, OE, ARMAX
and BJ, and prints

* the wall time of the identification (best of ``--repeat``) and of the
  whole directory run (CSV reading included);
* per structure the median and 90th percentile of |relative error| of tau
  and kappa against the truth, the median signed error (bias), the coverage
  of the 95 % confidence interval of tau and the number of flagged models;
* Table 1 and the tau-kappa correlation (BJ for all, as the paper) beside
  the paper's and beside the truth;
* the same time and errors for a peer package (pysib) run in the separate
  environment ``.venv-bench`` (``bash benchmarks/setup_bench_env.sh``), in a
  subprocess, on the same CSV files.

Usage::

    .venv/bin/python benchmarks/bench_sysid.py                  # 528 sets, seed 1
    .venv/bin/python benchmarks/bench_sysid.py --sets 100 --no-peer

Nothing here is asserted; the figures are printed (and written as JSON with
``--json``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STRUCTURES = ("arx", "oe", "armax", "bj")


# ----------------------------------------------------------------- peer worker
def peer_worker(data_dir: Path, out: Path, n_sets: int | None) -> None:
    """Runs inside .venv-bench: fit every file with pysib, time it, dump JSON."""
    import pysib

    files = sorted(p for p in data_dir.glob("site_*.csv"))[: n_sets or None]
    data = [np.loadtxt(p, delimiter=",", skiprows=1) for p in files]
    res: dict = {"names": [p.name for p in files], "time_s": {}, "tau_ms": {}, "kappa": {}, "errors": {}}
    fits = {
        "arx": lambda u, y: pysib.arx(u, y, 1, 2, 1),
        "oe": lambda u, y: pysib.oe(u, y, 2, 1, 1),
        "armax": lambda u, y: pysib.armax(u, y, 1, 2, 1, 1),
        "bj": lambda u, y: pysib.bj(u, y, 2, 1, 1, 1, 1),
    }
    for st, f in fits.items():
        taus, kaps, errs = [], [], 0
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for d in data:
                try:
                    _, m = f(d[:, 1], d[:, 2])
                    den = np.convolve(m["A"], m["F"])
                    p = np.max(np.abs(np.roots(den))) if len(den) > 1 else np.nan
                    tau = -1.0 / np.log(p) if 0 < p < 1 else np.inf
                    taus.append(float(tau))
                    kaps.append(float(np.sum(m["B"]) / np.sum(den)))
                except Exception:  # noqa: BLE001 - count peer failures, keep going
                    errs += 1
                    taus.append(float("nan"))
                    kaps.append(float("nan"))
        res["time_s"][st] = time.perf_counter() - t0
        res["tau_ms"][st] = [t if np.isfinite(t) else None for t in taus]
        res["kappa"][st] = [k if np.isfinite(k) else None for k in kaps]
        res["errors"][st] = errs
    out.write_text(json.dumps(res))


# ---------------------------------------------------------------------- helpers
def _errors(est, truth):
    est = np.asarray(est, dtype=float)
    rel = est / truth - 1.0
    ok = np.isfinite(rel)
    a = np.abs(rel[ok])
    return {
        "median_abs": float(np.median(a)),
        "p90_abs": float(np.percentile(a, 90)),
        "median_signed": float(np.median(rel[ok])),
        "n_undefined": int((~ok).sum()),
    }


def _fmt_err(e):
    return f"{100 * e['median_abs']:6.2f} {100 * e['p90_abs']:6.2f} {100 * e['median_signed']:+6.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", type=int, default=528)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats (best is reported)")
    ap.add_argument("--peer-python", type=Path, default=ROOT / ".venv-bench" / "bin" / "python")
    ap.add_argument("--peer-sets", type=int, default=None, help="limit the peer to N sets")
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("--peer-worker", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--peer-out", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.peer_worker:
        peer_worker(args.peer_worker, args.peer_out, args.peer_sets)
        return 0

    import retherm.sysid as sid
    from retherm.sysid import synthetic

    sites = synthetic.generate(args.sets, args.seed)
    tau_true = np.array([s.tau_s for s in sites]) * 1e3
    kap_true = np.array([s.kappa for s in sites])
    datasets = [sid.Dataset(s.name + ".csv", s.power_mw, s.delta_t_c, 1e-3) for s in sites]
    report: dict = {"sets": args.sets, "seed": args.seed}

    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = sid.identify_many(datasets, STRUCTURES, select="bj", progress=False)
        times.append(time.perf_counter() - t0)
    per_structure = {}
    for st in STRUCTURES:
        t0 = time.perf_counter()
        sid.identify_many(datasets, (st,), select=st, progress=False)
        per_structure[st] = time.perf_counter() - t0
    print(
        f"retherm.sysid: {args.sets} data sets x {len(STRUCTURES)} structures "
        f"(50 samples each) in {min(times):.3f} s (best of {args.repeat}; "
        f"all: {', '.join(f'{t:.3f}' for t in times)})"
    )
    print("  per structure alone: " + ", ".join(f"{k} {v:.3f} s" for k, v in per_structure.items()))
    report["time_s"] = min(times)
    report["time_per_structure_s"] = per_structure

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for s in sites:
            sid.write_csv(tmp / f"{s.name}.csv", s.t_ms, s.power_mw, s.delta_t_c)
        t0 = time.perf_counter()
        res_dir, _ = sid.identify_directory(tmp, STRUCTURES, "bj", progress=False)
        t_dir = time.perf_counter() - t0
        print(f"  with reading {args.sets} CSV files: {t_dir:.3f} s")
        report["time_with_io_s"] = t_dir

        # ---------------------------------------------------------- accuracy
        print("\naccuracy against the truth, |relative error| in %: median, p90, median signed")
        print(
            f"{'':7s}{'tau: med   p90   bias':>22s}   {'kappa: med   p90   bias':>24s}"
            f"   {'tau CI cover':>12s} {'flagged':>8s} {'not conv':>8s}"
        )
        report["accuracy"] = {}
        for st in STRUCTURES:
            ms = [s.models[st] for s in res.sets]
            et = _errors([m.tau_ms for m in ms], tau_true)
            ek = _errors([m.kappa for m in ms], kap_true)
            lo = np.array([m.tau_ci_ms[0] for m in ms])
            hi = np.array([m.tau_ci_ms[1] for m in ms])
            cover = float(np.mean((lo <= tau_true) & (tau_true <= hi)))
            nfl = sum(1 for m in ms if m.flags)
            nnc = sum(1 for m in ms if not m.converged)
            ok = np.array([not m.flags for m in ms])
            et_ok = _errors(np.array([m.tau_ms for m in ms])[ok], tau_true[ok])
            ek_ok = _errors(np.array([m.kappa for m in ms])[ok], kap_true[ok])
            print(f"{st:7s}{_fmt_err(et):>22s}   {_fmt_err(ek):>24s}   {100 * cover:11.1f}% {nfl:8d} {nnc:8d}")
            print(f"{'  unfl.':7s}{_fmt_err(et_ok):>22s}   {_fmt_err(ek_ok):>24s}")
            report["accuracy"][st] = {
                "tau": et,
                "kappa": ek,
                "tau_ci95_coverage": cover,
                "flagged": nfl,
                "not_converged": nnc,
                "tau_unflagged": et_ok,
                "kappa_unflagged": ek_ok,
            }

        # ------------------------------------------------ Table 1, correlation
        summ_all = res.summary(include_flagged=True)
        summ = res.summary()
        print()
        print(sid.format_table1(summ_all, "Table 1, BJ, all models"))
        print(sid.format_table1(summ, "Table 1, BJ, flagged excluded"))
        truth_t1 = {
            "n": args.sets,
            "n_excluded": 0,
            "bfr": {"min": float("nan"), "max": float("nan"), "mean": float("nan"), "std": float("nan")},
            "tau_ms": {
                "min": tau_true.min(),
                "max": tau_true.max(),
                "mean": tau_true.mean(),
                "std": tau_true.std(ddof=1),
            },
            "kappa": {
                "min": kap_true.min(),
                "max": kap_true.max(),
                "mean": kap_true.mean(),
                "std": kap_true.std(ddof=1),
            },
        }
        print(sid.format_table1(truth_t1, "the truth of these synthetic sites"))
        corr = res.correlation()
        tfit = sid.fit_correlation(tau_true * 1e-3, kap_true, method="ols")
        print("\ncorrelation kappa = a tau + b (+- band), BJ, unflagged:")
        for mth, f in corr["fits"].items():
            print(
                f"  {mth:7s} a = {f['slope_per_s']:6.2f} +- {f['slope_std']:.2f} /s, "
                f"b = {f['intercept']:.3f} +- {f['intercept_std']:.3f}, band {f['band']:.3f} "
                f"(95 %: {f['band_95']:.3f}), scatter {f['intrinsic_scatter']:.3f}"
            )
        print(
            f"  truth   a = {tfit.slope_per_s:6.2f} /s, b = {tfit.intercept:.3f}, band "
            f"{tfit.band:.3f} (generator: 17.33, 0.36, scatter 0.07 clipped at 0.2)"
        )
        print("  paper   a =  17.33 /s, b = 0.36, band 0.2")
        report["table1_all"] = summ_all
        report["table1_unflagged"] = summ
        report["correlation"] = corr

        # -------------------------------------------------------------- peer
        if not args.no_peer:
            report["peer"] = _run_peer(args, tmp, tau_true, kap_true)
    if args.json:
        args.json.write_text(json.dumps(report, indent=1, default=float))
    return 0


def _run_peer(args, data_dir, tau_true, kap_true):
    py = args.peer_python
    print(f"\npeer: pysib in {py}")
    if not py.exists():
        msg = f"{py} not found; run: bash benchmarks/setup_bench_env.sh"
        print("  not run: " + msg)
        return {"error": msg}
    out = data_dir / "peer.json"
    cmd = [str(py), str(Path(__file__).resolve()), "--peer-worker", str(data_dir), "--peer-out", str(out)]
    if args.peer_sets:
        cmd += ["--peer-sets", str(args.peer_sets)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        msg = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"
        print("  failed: " + msg)
        return {"error": msg, "stderr": proc.stderr[-2000:]}
    peer = json.loads(out.read_text())
    n = len(peer["names"])
    total = sum(peer["time_s"].values())
    print(
        f"  {n} data sets x 4 structures in {total:.2f} s "
        f"({', '.join(f'{k} {v:.2f} s' for k, v in peer['time_s'].items())})"
    )
    print(f"{'':7s}{'tau: med   p90   bias':>22s}   {'kappa: med   p90   bias':>24s}  failures")
    res = {"sets": n, "time_s": total, "time_per_structure_s": peer["time_s"], "accuracy": {}}
    for st in STRUCTURES:
        t = np.array([np.nan if v is None else v for v in peer["tau_ms"][st]], dtype=float)
        k = np.array([np.nan if v is None else v for v in peer["kappa"][st]], dtype=float)
        et, ek = _errors(t, tau_true[:n]), _errors(k, kap_true[:n])
        print(f"{st:7s}{_fmt_err(et):>22s}   {_fmt_err(ek):>24s}  {peer['errors'][st]}")
        res["accuracy"][st] = {"tau": et, "kappa": ek, "failures": peer["errors"][st]}
    return res


if __name__ == "__main__":
    sys.exit(main())
