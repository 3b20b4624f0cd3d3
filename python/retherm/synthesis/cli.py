"""``python tools/synth.py``: robust PID synthesis that writes the engine's config.

Exit codes: 0 the design meets its acceptance; 1 it does not (gamma above
the paper's PID's, not robustly stable, or, for ``--objective time``, no
improvement on the paper's worst cases); 2 bad usage or input.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import sys
import time
from pathlib import Path

from .. import __version__
from .errors import SynthesisError, UncertaintySetError
from .pid import PAPER_PID, Pid
from .uncertainty import UncertaintySet
from .weights import Weights

__all__ = ["main", "build_parser"]

TOOL = f"retherm synth {__version__}"


def build_parser(root: Path) -> argparse.ArgumentParser:
    """The argument parser (defaults relative to the repository `root`)."""
    ap = argparse.ArgumentParser(
        prog="synth.py",
        description="Robust fixed-structure H-infinity PID synthesis over the identified "
        "(tau, kappa) band; writes the engine's controller config.",
    )
    ap.add_argument(
        "--models",
        type=Path,
        default=None,
        help="models.json of tools/identify.py (default: ./models.json of the "
        "repository if it exists, else the paper's Table 1 and Eq. 4)",
    )
    ap.add_argument(
        "--paper-ranges", action="store_true", help="use the paper's Table 1 and Eq. 4 even if models.json exists"
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="config to write (default config/controller.toml, config/controller_time.toml for --objective time)",
    )
    ap.add_argument(
        "--objective",
        choices=("hinf", "time", "model_based"),
        default="hinf",
        help="hinf: minimise the worst-case ||[W_K KS; W_S S]||_inf (default); "
        "time: worst rise and overshoot of engine shots, H-inf check kept; "
        "model_based: the model-based controller over the band, the base "
        "config's PID as its fallback (config/model_based.toml)",
    )
    ap.add_argument(
        "--noise-c", type=float, default=0.5, help="model_based: OA noise, degC std per sample (default 0.5)"
    )
    ap.add_argument("--plots", type=Path, default=None, help="directory for PNG figures")
    ap.add_argument(
        "--base",
        type=Path,
        default=root / "config" / "paper_pid.toml",
        help="config giving [limits], [calibration], [aom], [supervisor] (default config/paper_pid.toml)",
    )
    ap.add_argument(
        "--weights",
        type=Path,
        default=None,
        help="TOML with [weights] ws_num, ws_den, wk_num, wk_den, wr_num, wr_den (default: the paper's)",
    )
    ap.add_argument(
        "--integrator",
        choices=("trapezoidal", "forward_euler", "backward_euler"),
        default="trapezoidal",
        help="PID integrator form (default trapezoidal)",
    )
    ap.add_argument(
        "--channels", choices=("d", "rd"), default="d", help="performance channel: d -> z (default) or [r, d] -> z"
    )
    ap.add_argument(
        "--disturbance", choices=("output", "input"), default="output", help="where d enters the loop (default output)"
    )
    ap.add_argument("--starts", type=int, default=8, help="random starts (default 8)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    ap.add_argument("--tol", type=float, default=0.01, help="robust loop tolerance on gamma (default 0.01 = 1 %%)")
    ap.add_argument(
        "--gamma-max",
        type=float,
        default=None,
        help="time objective: H-inf bound (default: the paper PID's gamma; 'inf' for none, robust stability kept)",
    )
    ap.add_argument(
        "--maxfev", type=int, default=400, help="time objective: Nelder-Mead evaluations per run (default 400)"
    )
    ap.add_argument(
        "--time-starts",
        type=int,
        default=3,
        help="time objective: starts of the chosen design, the paper's and random perturbations of it (default 3)",
    )
    ap.add_argument("--json", type=Path, default=None, help="write all figures as JSON")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    return ap


def _uncertainty(args, root: Path) -> UncertaintySet:
    if args.paper_ranges:
        return UncertaintySet.paper()
    if args.models is not None:
        return UncertaintySet.from_models_json(args.models)
    default = root / "models.json"
    if default.exists():
        return UncertaintySet.from_models_json(default)
    return UncertaintySet.paper()


def _progress(args, total, desc):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=args.quiet, file=sys.stderr, leave=True, dynamic_ncols=True)


def _compact(d):
    """Figures for the config's provenance."""
    t = d["time"]
    return {
        "gamma": d["gamma"],
        "gamma_ab13dd": d.get("gamma_ab13dd", math.inf),
        "gamma_rd": d["gamma_rd"],
        "robustly_stable": d["robustly_stable"],
        "kappa_gain_margin": d["kappa_gain_margin"],
        "phase_margin_deg": d["margins"]["phase_margin_deg"],
        "delay_margin_ms": d["margins"]["delay_margin_ms"],
        "ms": d["margins"]["ms"],
        "worst_rise_true_ms": t["true_worst_rise_ms"],
        "worst_overshoot_true_pct": t["true_worst_overshoot_pct"],
        "t_ratio_true_pct": list(t["true_t_ratio_pct"]),
    }


def _rel(path, root: Path) -> str:
    """`path` relative to the repository root when inside it."""
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except (ValueError, OSError):
        return str(path)


def main(argv=None, root: Path | None = None) -> int:
    """Run the CLI; returns the exit code."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[3]
    ap = build_parser(root)
    args = ap.parse_args(argv)
    if args.starts < 1 or not 0 < args.tol < 1 or args.maxfev < 10 or args.time_starts < 1:
        ap.print_usage(sys.stderr)
        print("synth.py: error: --starts >= 1, --time-starts >= 1, 0 < --tol < 1, --maxfev >= 10", file=sys.stderr)
        return 2
    out = (
        args.out
        or root
        / "config"
        / {"hinf": "controller.toml", "time": "controller_time.toml", "model_based": "model_based.toml"}[args.objective]
    )
    from .configio import load_base, write_config

    try:
        uset = _uncertainty(args, root)
        weights = Weights.from_toml(args.weights) if args.weights else Weights()
        base = load_base(args.base)
    except (UncertaintySetError, ValueError, OSError) as exc:
        print(f"synth.py: error: {exc}", file=sys.stderr)
        return 2

    if args.objective == "model_based":
        return _model_based(args, uset, base, out, root)

    from .report import evaluate_design, format_table

    print(f"{TOOL}: objective {args.objective}; uncertainty set {uset.describe()}")
    template = Pid(1.0, 0.01, 0.0, base.ts_s, args.integrator)
    paper_pf = (list(weights.wr_num), list(weights.wr_den))
    paper_pid = Pid(PAPER_PID.kp_mw_per_c, PAPER_PID.ti_s, PAPER_PID.td_s, base.ts_s, args.integrator)
    t0 = time.perf_counter()
    results, extra = [], {}
    try:
        if args.objective == "hinf":
            from .robust import robust_synthesis

            bar = _progress(args, None, "H-inf tuning (starts)")
            res = robust_synthesis(
                uset,
                template,
                weights,
                args.channels,
                args.disturbance,
                n_starts=args.starts,
                rel_tol=args.tol,
                seed=args.seed,
                progress=bar,
            )
            bar.close()
            t_synth = time.perf_counter() - t0
            pid, prefilter = res.pid, paper_pf
            extra = {
                "rounds": res.iterations,
                "scenarios": int(res.scenarios[0].size),
                "history": res.history,
                "synthesis_s": t_synth,
                "scenario_tau_ms": list(map(float, res.scenarios[0])),
                "scenario_kappa": list(map(float, res.scenarios[1])),
            }
            label = "H-inf (synth)"
        else:
            from .timedesign import Prefilter, time_synthesis

            bar = _progress(args, args.time_starts + 8, "time-domain tuning")
            best, front, ref, info = time_synthesis(
                uset,
                paper_pid,
                Prefilter(tuple(paper_pf[0]), tuple(paper_pf[1])),
                gamma_max=args.gamma_max,
                base=base,
                weights=weights,
                maxfev=args.maxfev,
                n_starts=args.time_starts,
                seed=args.seed,
                progress=bar,
                channels=args.channels,
                disturbance=args.disturbance,
            )
            bar.close()
            t_synth = time.perf_counter() - t0
            if best is None:
                raise SynthesisError("the time objective found no design within the H-infinity check")
            pid, prefilter = best.pid, (list(best.prefilter.num), list(best.prefilter.den))
            extra = {
                "synthesis_s": t_synth,
                "front": [
                    {
                        "worst_rise_ms": d.worst_rise_ms,
                        "worst_overshoot_pct": d.worst_overshoot_pct,
                        "gamma": d.gamma,
                        "rise_cap_ms": d.m_cap,
                        "pid": d.pid.describe(),
                        "prefilter": d.prefilter.describe(),
                    }
                    for d in front
                ],
                "reference_design_grid": {
                    "worst_rise_ms": ref.worst_rise_ms,
                    "worst_overshoot_pct": ref.worst_overshoot_pct,
                    "gamma": ref.gamma,
                },
                **info,
            }
            label = "time (synth)"
    except SynthesisError as exc:
        print(f"synth.py: synthesis failed: {exc}", file=sys.stderr)
        return 1
    print(f"synthesis: {pid.describe()} in {t_synth:.2f} s")

    bar = _progress(args, 8, "verification")
    paper = evaluate_design(
        "paper PID", paper_pid, paper_pf, uset, weights, base, args.disturbance, progress=bar, channels=args.channels
    )
    mine = evaluate_design(
        label, pid, prefilter, uset, weights, base, args.disturbance, progress=bar, channels=args.channels
    )
    bar.close()
    results = [paper, mine]
    t_total = time.perf_counter() - t0

    # acceptance
    problems = []
    g_mine = mine.get("gamma_ab13dd", math.inf)
    g_paper = paper.get("gamma_ab13dd", math.inf)
    if not mine["robustly_stable"]:
        problems.append("not robustly stable over the band")
    if args.objective == "hinf" or args.gamma_max is None:
        if not g_mine <= g_paper * (1.0 + 1e-9):
            problems.append(f"worst-case gamma {g_mine:.6f} above the paper PID's {g_paper:.6f}")
    elif not g_mine <= args.gamma_max * (1.0 + 1e-9):
        problems.append(f"worst-case gamma {g_mine:.6f} above --gamma-max {args.gamma_max}")
    if args.objective == "time":
        pt, mt = paper["time"], mine["time"]
        r0, m0 = pt["true_worst_rise_ms"], pt["true_worst_overshoot_pct"]
        r1, m1 = mt["true_worst_rise_ms"], mt["true_worst_overshoot_pct"]
        if not (r1 <= r0 and m1 <= m0 and (r1 < r0 or m1 < m0)):
            problems.append(
                f"does not improve on the paper's worst cases (rise {r1:.2f} vs {r0:.2f} ms, M {m1:.2f} vs {m0:.2f} %)"
            )

    print()
    print(format_table(results))
    print()
    if args.objective == "hinf":
        for h in extra["history"]:
            print(
                f"robust loop round {h['round']}: {h['scenarios']} scenario plants, gamma "
                f"{h['gamma']:.6f}, worst plant of the set {h['worst_gamma']:.6f} at tau "
                f"{h['worst_tau_ms']:.2f} ms, kappa {h['worst_kappa']:.3f} ({h['seconds']:.2f} s)"
            )
    else:
        print(
            "trade-off front (worst over the verification grid, true temperature; "
            f"H-inf bound {extra['gamma_max']:.4f}):"
        )
        for f in extra["front"]:
            print(
                f"  worst rise {f['worst_rise_ms']:7.2f} ms   worst M {f['worst_overshoot_pct']:6.2f} %"
                f"   gamma {f['gamma']:.4f}   {f['pid']}; prefilter {f['prefilter']}"
            )
    d_gamma = (g_mine - g_paper) / g_paper * 100.0
    print(
        f"gamma: {g_mine:.6f} vs the paper PID's {g_paper:.6f} ({d_gamma:+.2f} %); "
        f"synthesis {t_synth:.2f} s, with verification {t_total:.2f} s"
    )

    header = (
        f"Controller written by {TOOL} (python tools/synth.py --objective "
        f"{args.objective}).\n{pid.describe()}\n"
        f"worst-case gamma {g_mine:.6f} (paper PID {g_paper:.6f}) over "
        f"{uset.describe()}\nDo not edit by hand: rerun tools/synth.py."
    )
    models_sha = uset.sha256 or ""
    prov = {
        "tool": TOOL,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "objective": args.objective,
        "channels": args.channels,
        "disturbance": args.disturbance,
        "weights": weights.source,
        "uncertainty_source": _rel(uset.source, root),
        "models_sha256": models_sha,
        "tau_ms_range": [uset.tau_min_ms, uset.tau_max_ms],
        "kappa_range": [uset.kappa_min, uset.kappa_max],
        "correlation": {"slope_per_s": uset.slope_per_s, "intercept": uset.intercept, "band": uset.band},
        "gamma": g_mine,
        "gamma_paper_pid": g_paper,
        "worst_plant_tau_ms": mine["worst_plant"]["tau_ms"],
        "worst_plant_kappa": mine["worst_plant"]["kappa"],
        "robustly_stable": bool(mine["robustly_stable"]),
        "kappa_gain_margin": mine["kappa_gain_margin"],
        "phase_margin_deg": mine["margins"]["phase_margin_deg"],
        "delay_margin_ms": mine["margins"]["delay_margin_ms"],
        "ms": mine["margins"]["ms"],
        "worst_rise_true_ms": mine["time"]["true_worst_rise_ms"],
        "worst_overshoot_true_pct": mine["time"]["true_worst_overshoot_pct"],
        "synthesis_s": round(t_synth, 3),
        "base_config": _rel(args.base, root),
        "base_sha256": hashlib.sha256(Path(args.base).read_bytes()).hexdigest(),
        "accepted": not problems,
    }
    try:
        write_config(out, pid, prefilter, base, prov, header)
    except (SynthesisError, OSError) as exc:
        print(f"synth.py: cannot write {out}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")

    if args.plots is not None:
        _plots(
            args.plots,
            uset,
            weights,
            base,
            paper_pid,
            paper_pf,
            pid,
            prefilter,
            paper,
            mine,
            extra,
            args.objective,
            label,
        )
        print(f"plots in {args.plots}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "tool": TOOL,
                    "uncertainty": uset.to_dict(),
                    "results": results,
                    "synthesis": extra,
                    "problems": problems,
                },
                indent=1,
                default=float,
            )
        )
    if problems:
        for p in problems:
            print(f"synth.py: acceptance failed: {p}", file=sys.stderr)
        return 1
    return 0


def _model_based(args, uset, base, out: Path, root: Path) -> int:
    """--objective model_based: write the config and report its band figures."""
    from .model_based import ModelBasedDesign, band_figures, model_based_config, write_model_based_config

    print(f"{TOOL}: objective model_based; uncertainty set {uset.describe()}")
    try:
        cfg = model_based_config(uset, base, ModelBasedDesign(noise_c=args.noise_c, noise_max_c=3.0 * args.noise_c))
    except ValueError as exc:
        print(f"synth.py: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    fig = band_figures(cfg, uset)
    print(
        f"band, noise-free, {fig['shots']} shots (41 log-tau x 7 kappa x aims 30-50 degC): worst time "
        f"to 99 % {fig['worst_t99_ms']:.1f} ms, worst peak over the aim {fig['worst_peak_over_c']:.3f} "
        f"degC, T_ratio after t99 {fig['t_ratio_after_t99_pct'][0]:.2f}-"
        f"{fig['t_ratio_after_t99_pct'][1]:.2f} %, fallbacks {fig['fallbacks']}, faults "
        f"{fig['faults']} ({time.perf_counter() - t0:.1f} s)"
    )
    header = (
        f"Model-based controller written by {TOOL} (python tools/synth.py --objective "
        f"model_based).\nCandidate set: {uset.describe()},\nwidened by "
        f"{cfg.model_based.margin_rel * 100:g} %; the [pid] section is its fallback.\n"
        "Do not edit by hand: rerun tools/synth.py."
    )
    prov = {
        "tool": TOOL,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "objective": "model_based",
        "uncertainty_source": _rel(uset.source, root),
        "models_sha256": uset.sha256 or "",
        "noise_c": args.noise_c,
        "base_config": _rel(args.base, root),
        "base_sha256": hashlib.sha256(Path(args.base).read_bytes()).hexdigest(),
        **fig,
    }
    try:
        write_model_based_config(out, cfg, prov, header)
    except (SynthesisError, OSError) as exc:
        print(f"synth.py: cannot write {out}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    ok = fig["faults"] == 0 and fig["fallbacks"] == 0
    if not ok:
        print("synth.py: acceptance failed: faults or fallbacks on in-band sites", file=sys.stderr)
    return 0 if ok else 1


def _plots(d, uset, weights, base, paper_pid, paper_pf, pid, prefilter, paper, mine, extra, objective, label):
    from . import plots
    from .verify import engine_config

    d.mkdir(parents=True, exist_ok=True)
    plots.plot_sensitivities(
        [("paper PID", paper_pid, paper["gamma"]), (label, pid, mine["gamma"])], uset, d / "sensitivities.png", weights
    )
    plots.plot_shots(
        [("paper PID", engine_config(paper_pid, paper_pf, base)), (label, engine_config(pid, prefilter, base))],
        uset,
        d / "shots.png",
    )
    marks = []
    for r, mk, size in ((paper, ("rs", "rD", "r^"), 15), (mine, ("bs", "bD", "b^"), 8)):
        marks += [
            (f"{r['label']}: worst gamma", r["worst_plant"]["tau_ms"], r["worst_plant"]["kappa"], mk[0], size),
            (f"{r['label']}: worst rise", *r["time"]["true_at_rise"][:2], mk[1], size),
            (f"{r['label']}: worst M", *r["time"]["true_at_overshoot"][:2], mk[2], size),
        ]
    sc = None
    if "scenario_tau_ms" in extra:
        sc = (extra["scenario_tau_ms"], extra["scenario_kappa"])
    plots.plot_band(uset, d / "band.png", sc, marks)
    if objective == "time":
        front = [(f["worst_rise_ms"], f["worst_overshoot_pct"]) for f in extra["front"]]
        pts = [
            ("paper PID", paper["time"]["true_worst_rise_ms"], paper["time"]["true_worst_overshoot_pct"], "r*"),
            (label, mine["time"]["true_worst_rise_ms"], mine["time"]["true_worst_overshoot_pct"], "bs"),
        ]
        plots.plot_tradeoff(front, d / "tradeoff.png", pts)
