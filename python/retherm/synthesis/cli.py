"""``python tools/synth.py`` (``retherm-synth``): robust PID synthesis that writes the engine's config.

Exit codes: 0 the design meets its acceptance; 1 it does not (gamma above
the paper's PID's, not robustly stable, or, for ``--objective time``, no
improvement on the paper's worst cases); 2 bad usage or input.

Defaults are relative to the checkout the package is imported from
(``config/paper_pid.toml`` as the base, ``models.json`` of its root,
``config/controller.toml`` written); outside a checkout the base is the
shipped config (:mod:`retherm.configs`) and the current directory takes the
checkout's place.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from retherm import _core

from .. import __version__, configs
from ..locations import checkout
from ..outputs import dir_problem, file_problem
from .errors import SynthesisError, UncertaintySetError
from .pid import PAPER_PID, Pid
from .uncertainty import UncertaintySet
from .weights import Weights

if TYPE_CHECKING:
    from retherm._core import EngineConfig

    from .report import DesignEvaluation
    from .robust import RobustResult
    from .timedesign import TimeDesign

__all__ = ["main", "build_parser"]

TOOL = f"retherm synth {__version__}"
#: the config written without --out, by objective
OUT_NAMES = {"hinf": "controller.toml", "time": "controller_time.toml", "model_based": "model_based.toml"}


def _add_band_and_output_options(ap: argparse.ArgumentParser) -> None:
    """Where the band comes from (models.json or the paper's ranges) and which config is written."""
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


def _add_objective_and_plot_options(ap: argparse.ArgumentParser) -> None:
    """What is optimised (and the model-based objective's noise level), and where its figures go."""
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


def _add_loop_options(ap: argparse.ArgumentParser) -> None:
    """The loop designed: the base config, the weights, the PID form and where the disturbance enters."""
    ap.add_argument(
        "--base",
        type=Path,
        default=None,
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
        choices=tuple(_core.INTEGRATOR_FORM_NAMES),  # the engine's own name table
        default=_core.Name(_core.IntegratorForm.kTrapezoidal),
        help="PID integrator form (default %(default)s, the paper's)",
    )
    ap.add_argument(
        "--channels", choices=("d", "rd"), default="d", help="performance channel: d -> z (default) or [r, d] -> z"
    )
    ap.add_argument(
        "--disturbance", choices=("output", "input"), default="output", help="where d enters the loop (default output)"
    )


def _add_search_options(ap: argparse.ArgumentParser) -> None:
    """The searches: starts, seed and tolerance of the H-infinity loop; bound and budget of the time objective."""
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


def _add_verification_and_report_options(ap: argparse.ArgumentParser) -> None:
    """The dead times the verification repeats its figures at, and the report's JSON and progress bars."""
    ap.add_argument(
        "--dead-time-us",
        type=float,
        nargs="+",
        default=[150.0, 400.0],
        metavar="US",
        help="loop dead times (us, from a step's newest OA sample to the laser applying its command: what"
        " the engine reports as dead_time) at which gamma, robust stability and the margins of both PIDs"
        " are evaluated again, so a lab sees what its bridge costs (default 150 400; each in [0, Ts))",
    )
    ap.add_argument("--json", type=Path, default=None, help="write all figures as JSON")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")


def build_parser(root: Path | None = None) -> argparse.ArgumentParser:
    """The argument parser (defaults are resolved by :func:`main`, relative to the checkout `root`)."""
    ap = argparse.ArgumentParser(
        prog="synth.py",
        description="Robust fixed-structure H-infinity PID synthesis over the identified "
        "(tau, kappa) band; writes the engine's controller config.",
    )
    _add_band_and_output_options(ap)
    _add_objective_and_plot_options(ap)
    _add_loop_options(ap)
    _add_search_options(ap)
    _add_verification_and_report_options(ap)
    return ap


@dataclass
class Inputs:
    """What a design is made over and for: the band, the weights, the base config."""

    uset: UncertaintySet
    weights: Weights
    base: EngineConfig  # [limits], [calibration], [aom], [supervisor] of the design (configio.load_base)
    base_path: Path
    out: Path

    @property
    def paper_prefilter(self) -> tuple[list[float], list[float]]:
        return (list(self.weights.wr_num), list(self.weights.wr_den))


@dataclass
class Synthesis:
    """A synthesised design before its verification.

    ``robust`` is the H-infinity loop's result (``--objective hinf``);
    ``front``, ``reference`` and ``info`` are the time objective's trade-off
    front, reference design and figures.
    """

    label: str
    pid: Pid
    prefilter: tuple[list[float], list[float]]
    seconds: float
    robust: RobustResult | None = None
    front: list[TimeDesign] = field(default_factory=list)
    reference: TimeDesign | None = None
    info: dict = field(default_factory=dict)

    @property
    def scenarios(self) -> tuple[list[float], list[float]] | None:
        """The robust loop's final scenario plants (tau ms, kappa), if any."""
        if self.robust is None:
            return None
        return list(map(float, self.robust.scenarios[0])), list(map(float, self.robust.scenarios[1]))

    def to_dict(self) -> dict:
        """The ``synthesis`` section of ``--json``."""
        if self.robust is not None:
            tau, kappa = self.scenarios
            return {
                "rounds": self.robust.iterations,
                "scenarios": int(self.robust.scenarios[0].size),
                "history": self.robust.history,
                "synthesis_s": self.seconds,
                "scenario_tau_ms": tau,
                "scenario_kappa": kappa,
            }
        ref = self.reference
        return {
            "synthesis_s": self.seconds,
            "front": [
                {
                    "worst_rise_ms": d.worst_rise_ms,
                    "worst_overshoot_pct": d.worst_overshoot_pct,
                    "gamma": d.gamma,
                    "rise_cap_ms": d.m_cap,
                    "pid": d.pid.describe(),
                    "prefilter": d.prefilter.describe(),
                }
                for d in self.front
            ],
            "reference_design_grid": {
                "worst_rise_ms": ref.worst_rise_ms,
                "worst_overshoot_pct": ref.worst_overshoot_pct,
                "gamma": ref.gamma,
            },
            **self.info,
        }


@dataclass
class Verdict:
    """The paper's PID and the design, evaluated alike, and what fails the acceptance."""

    paper: DesignEvaluation
    mine: DesignEvaluation
    problems: list[str]
    seconds: float  # synthesis and verification

    @property
    def gamma(self) -> float:
        return self.mine.gamma_ab13dd

    @property
    def gamma_paper(self) -> float:
        return self.paper.gamma_ab13dd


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


def _rel(path, root: Path) -> str:
    """`path` relative to the repository root when inside it."""
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except (ValueError, OSError):
        return str(path)


def _inputs(args, root: Path, in_checkout: bool) -> Inputs:
    """The band, weights and base config, and where the config goes.

    Raises
    ------
    UncertaintySetError, ValueError, OSError
        Unusable input (exit status 2).
    """
    from .configio import load_base

    base_path = args.base or (
        root / "config" / configs.PAPER_PID if in_checkout else configs.config_path(configs.PAPER_PID)
    )
    name = OUT_NAMES[args.objective]
    out = args.out or (root / "config" / name if in_checkout else root / name)
    uset = _uncertainty(args, root)
    weights = Weights.from_toml(args.weights) if args.weights else Weights()
    return Inputs(uset, weights, load_base(base_path), Path(base_path), out)


def _paper_pid(args, inp: Inputs) -> Pid:
    return Pid(PAPER_PID.kp_mw_per_c, PAPER_PID.ti_s, PAPER_PID.td_s, inp.base.ts_s, args.integrator)


def _synthesise_hinf(args, inp: Inputs) -> Synthesis:
    from .robust import robust_synthesis

    t0 = time.perf_counter()
    bar = _progress(args, None, "H-inf tuning (starts)")
    res = robust_synthesis(
        inp.uset,
        Pid(1.0, 0.01, 0.0, inp.base.ts_s, args.integrator),
        inp.weights,
        args.channels,
        args.disturbance,
        n_starts=args.starts,
        rel_tol=args.tol,
        seed=args.seed,
        progress=bar,
    )
    bar.close()
    return Synthesis("H-inf (synth)", res.pid, inp.paper_prefilter, time.perf_counter() - t0, robust=res)


def _synthesise_time(args, inp: Inputs) -> Synthesis:
    from .timedesign import Prefilter, time_synthesis

    t0 = time.perf_counter()
    pf = inp.paper_prefilter
    bar = _progress(args, args.time_starts + 8, "time-domain tuning")
    best, front, ref, info = time_synthesis(
        inp.uset,
        _paper_pid(args, inp),
        Prefilter(tuple(pf[0]), tuple(pf[1])),
        gamma_max=args.gamma_max,
        base=inp.base,
        weights=inp.weights,
        maxfev=args.maxfev,
        n_starts=args.time_starts,
        seed=args.seed,
        progress=bar,
        channels=args.channels,
        disturbance=args.disturbance,
    )
    bar.close()
    seconds = time.perf_counter() - t0
    if best is None:
        raise SynthesisError("the time objective found no design within the H-infinity check")
    prefilter = (list(best.prefilter.num), list(best.prefilter.den))
    return Synthesis("time (synth)", best.pid, prefilter, seconds, front=front, reference=ref, info=info)


def _acceptance(args, paper: DesignEvaluation, mine: DesignEvaluation) -> list[str]:
    """Why the design is not accepted (empty: accepted)."""
    problems = []
    g_mine, g_paper = mine.gamma_ab13dd, paper.gamma_ab13dd
    if not math.isfinite(g_mine):
        problems.append(f"worst-case gamma {g_mine} is not finite")
    if not mine.robustly_stable:
        problems.append("not robustly stable over the band")
    if args.objective == "hinf" or args.gamma_max is None:
        if not g_mine <= g_paper * (1.0 + 1e-9):
            problems.append(f"worst-case gamma {g_mine:.6f} above the paper PID's {g_paper:.6f}")
    elif not g_mine <= args.gamma_max * (1.0 + 1e-9):
        problems.append(f"worst-case gamma {g_mine:.6f} above --gamma-max {args.gamma_max}")
    if args.objective == "time":
        r0, m0 = paper.time.true_worst_rise_ms, paper.time.true_worst_overshoot_pct
        r1, m1 = mine.time.true_worst_rise_ms, mine.time.true_worst_overshoot_pct
        if not (r1 <= r0 and m1 <= m0 and (r1 < r0 or m1 < m0)):
            problems.append(
                f"does not improve on the paper's worst cases (rise {r1:.2f} vs {r0:.2f} ms, M {m1:.2f} vs {m0:.2f} %)"
            )
    return problems


def _verify(args, inp: Inputs, syn: Synthesis, t0: float) -> Verdict:
    """The paper's PID and the design through the same evaluation, and the acceptance."""
    from .report import evaluate_design

    bar = _progress(args, 8 + 2 * len(args.dead_time_us), "verification")
    common = dict(progress=bar, channels=args.channels, dead_times_us=tuple(args.dead_time_us))
    paper = evaluate_design(
        "paper PID",
        _paper_pid(args, inp),
        inp.paper_prefilter,
        inp.uset,
        inp.weights,
        inp.base,
        args.disturbance,
        **common,
    )
    mine = evaluate_design(
        syn.label, syn.pid, syn.prefilter, inp.uset, inp.weights, inp.base, args.disturbance, **common
    )
    bar.close()
    return Verdict(paper, mine, _acceptance(args, paper, mine), time.perf_counter() - t0)


def _print_results(args, syn: Synthesis, verdict: Verdict) -> None:
    from .report import format_table

    print()
    print(format_table([verdict.paper, verdict.mine]))
    print()
    if syn.robust is not None:
        for h in syn.robust.history:
            print(
                f"robust loop round {h['round']}: {h['scenarios']} scenario plants, gamma "
                f"{h['gamma']:.6f}, worst plant of the set {h['worst_gamma']:.6f} at tau "
                f"{h['worst_tau_ms']:.2f} ms, kappa {h['worst_kappa']:.3f} ({h['seconds']:.2f} s)"
            )
    else:
        print(
            "trade-off front (worst over the verification grid, true temperature; "
            f"H-inf bound {syn.info['gamma_max']:.4f}):"
        )
        for d in syn.front:
            print(
                f"  worst rise {d.worst_rise_ms:7.2f} ms   worst M {d.worst_overshoot_pct:6.2f} %"
                f"   gamma {d.gamma:.4f}   {d.pid.describe()}; prefilter {d.prefilter.describe()}"
            )
    g_mine, g_paper = verdict.gamma, verdict.gamma_paper
    d_gamma = (g_mine - g_paper) / g_paper * 100.0
    print(
        f"gamma: {g_mine:.6f} vs the paper PID's {g_paper:.6f} ({d_gamma:+.2f} %); "
        f"synthesis {syn.seconds:.2f} s, with verification {verdict.seconds:.2f} s"
    )


def _provenance(args, inp: Inputs, syn: Synthesis, verdict: Verdict, root: Path) -> dict:
    """The config's [provenance]: where the design comes from and its figures."""
    uset, mine = inp.uset, verdict.mine
    return {
        "tool": TOOL,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "objective": args.objective,
        "channels": args.channels,
        "disturbance": args.disturbance,
        "weights": inp.weights.source,
        "uncertainty_source": _rel(uset.source, root),
        "models_sha256": uset.sha256 or "",
        "tau_ms_range": [uset.tau_min_ms, uset.tau_max_ms],
        "kappa_range": [uset.kappa_min, uset.kappa_max],
        "correlation": uset.correlation(),
        "gamma": verdict.gamma,
        "gamma_paper_pid": verdict.gamma_paper,
        "worst_plant_tau_ms": mine.worst_plant.tau_ms,
        "worst_plant_kappa": mine.worst_plant.kappa,
        "robustly_stable": bool(mine.robustly_stable),
        "kappa_gain_margin": mine.kappa_gain_margin,
        "phase_margin_deg": mine.margins.phase_margin_deg,
        "delay_margin_ms": mine.margins.delay_margin_ms,
        "ms": mine.margins.ms,
        "worst_rise_true_ms": mine.time.true_worst_rise_ms,
        "worst_overshoot_true_pct": mine.time.true_worst_overshoot_pct,
        "synthesis_s": round(syn.seconds, 3),
        "base_config": _rel(inp.base_path, root),
        "base_sha256": hashlib.sha256(inp.base_path.read_bytes()).hexdigest(),
        "accepted": not verdict.problems,
    }


def _write_design(args, inp: Inputs, syn: Synthesis, verdict: Verdict, root: Path) -> bool:
    """Write the config (False, after saying why, if it cannot be written)."""
    from .configio import write_config

    header = (
        f"Controller written by {TOOL} (python tools/synth.py --objective "
        f"{args.objective}).\n{syn.pid.describe()}\n"
        f"worst-case gamma {verdict.gamma:.6f} (paper PID {verdict.gamma_paper:.6f}) over "
        f"{inp.uset.describe()}\nDo not edit by hand: rerun tools/synth.py."
    )
    out = rejected_path(inp.out) if verdict.problems else inp.out
    try:
        write_config(out, syn.pid, syn.prefilter, inp.base, _provenance(args, inp, syn, verdict, root), header)
    except (SynthesisError, OSError) as exc:
        print(f"synth.py: cannot write {out}: {exc}", file=sys.stderr)
        return False
    print(f"wrote {out}" + (f" (not accepted: {inp.out} is left as it was)" if verdict.problems else ""))
    return True


def _write_json(path: Path, inp: Inputs, syn: Synthesis, verdict: Verdict) -> None:
    from .configio import write_atomically

    doc = {
        "tool": TOOL,
        "uncertainty": inp.uset.to_dict(),
        "results": [verdict.paper.to_dict(), verdict.mine.to_dict()],
        "synthesis": syn.to_dict(),
        "problems": verdict.problems,
    }
    write_atomically(path, json.dumps(doc, indent=1, default=float))


def _usage_problem(args) -> str:
    """What is wrong with the numeric options argparse cannot judge ('' if nothing)."""
    if args.seed < 0:
        return f"--seed {args.seed}: must be >= 0"
    if args.gamma_max is not None and not args.gamma_max > 0:  # inf: no bound; nan and <= 0 are no bound at all
        return f"--gamma-max {args.gamma_max}: must be > 0 ('inf' for no bound)"
    if args.objective == "model_based" and not (math.isfinite(args.noise_c) and args.noise_c > 0):
        return f"--noise-c {args.noise_c}: must be a finite noise level > 0 degC"
    for d in args.dead_time_us:  # the plant model's fractional delay holds within one period
        if not 0.0 <= d < 1000.0:
            return f"--dead-time-us {d}: must be a dead time in [0, 1000) us (one 1 ms period)"
    return ""


def rejected_path(out: Path) -> Path:
    """Where a design that fails its acceptance is written: beside `out`, never over it."""
    return out.with_name(f"{out.stem}.rejected{out.suffix or '.toml'}")


def main(argv=None, root: Path | None = None) -> int:
    """Run the CLI; returns the exit code."""
    in_checkout = root is not None or checkout() is not None
    root = Path(root) if root is not None else (checkout() or Path.cwd())
    ap = build_parser(root)
    args = ap.parse_args(argv)
    if args.starts < 1 or not 0 < args.tol < 1 or args.maxfev < 10 or args.time_starts < 1:
        ap.print_usage(sys.stderr)
        print("synth.py: error: --starts >= 1, --time-starts >= 1, 0 < --tol < 1, --maxfev >= 10", file=sys.stderr)
        return 2
    usage = _usage_problem(args)
    if usage:
        ap.error(usage)
    try:
        inp = _inputs(args, root, in_checkout)
    except (UncertaintySetError, ValueError, OSError) as exc:
        print(f"synth.py: error: {exc}", file=sys.stderr)
        return 2
    problem = (
        file_problem(inp.out, "--out")
        or (file_problem(args.json, "--json") if args.json else "")
        or dir_problem(args.plots, "--plots")
    )
    if problem:  # before the synthesis: minutes are not spent on a design that cannot be written
        print(f"synth.py: error: {problem}", file=sys.stderr)
        return 2
    if args.objective == "model_based":
        return _model_based(args, inp, root)

    print(f"{TOOL}: objective {args.objective}; uncertainty set {inp.uset.describe()}")
    t0 = time.perf_counter()
    try:
        syn = (_synthesise_hinf if args.objective == "hinf" else _synthesise_time)(args, inp)
    except SynthesisError as exc:
        print(f"synth.py: synthesis failed: {exc}", file=sys.stderr)
        return 1
    print(f"synthesis: {syn.pid.describe()} in {syn.seconds:.2f} s")
    verdict = _verify(args, inp, syn, t0)
    _print_results(args, syn, verdict)
    if not _write_design(args, inp, syn, verdict, root):
        return 2
    if args.plots is not None:
        _plots(args.plots, inp, syn, verdict, args.objective)
        print(f"plots in {args.plots}")
    if args.json is not None:
        _write_json(args.json, inp, syn, verdict)
    for p in verdict.problems:
        print(f"synth.py: acceptance failed: {p}", file=sys.stderr)
    return 1 if verdict.problems else 0


def _model_based(args, inp: Inputs, root: Path) -> int:
    """--objective model_based: write the config and report its band figures."""
    from .model_based import ModelBasedDesign, band_figures, model_based_config, write_model_based_config

    uset = inp.uset
    print(f"{TOOL}: objective model_based; uncertainty set {uset.describe()}")
    try:
        cfg = model_based_config(uset, inp.base, ModelBasedDesign(noise_c=args.noise_c, noise_max_c=3.0 * args.noise_c))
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
        "base_config": _rel(inp.base_path, root),
        "base_sha256": hashlib.sha256(inp.base_path.read_bytes()).hexdigest(),
        **fig,
    }
    ok = fig["faults"] == 0 and fig["fallbacks"] == 0
    out = inp.out if ok else rejected_path(inp.out)
    try:
        write_model_based_config(out, cfg, prov, header)
    except (SynthesisError, OSError) as exc:
        print(f"synth.py: cannot write {out}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}" + ("" if ok else f" (not accepted: {inp.out} is left as it was)"))
    if not ok:
        print("synth.py: acceptance failed: faults or fallbacks on in-band sites", file=sys.stderr)
    return 0 if ok else 1


def _plots(d: Path, inp: Inputs, syn: Synthesis, verdict: Verdict, objective: str) -> None:
    from . import plots
    from .verify import engine_config

    paper, mine = verdict.paper, verdict.mine
    d.mkdir(parents=True, exist_ok=True)
    plots.plot_sensitivities(
        [("paper PID", paper.pid, paper.gamma), (syn.label, syn.pid, mine.gamma)],
        inp.uset,
        d / "sensitivities.png",
        inp.weights,
    )
    plots.plot_shots(
        [
            ("paper PID", engine_config(paper.pid, inp.paper_prefilter, inp.base)),
            (syn.label, engine_config(syn.pid, syn.prefilter, inp.base)),
        ],
        inp.uset,
        d / "shots.png",
    )
    marks = []
    for r, mk, size in ((paper, ("rs", "rD", "r^"), 15), (mine, ("bs", "bD", "b^"), 8)):
        marks += [
            (f"{r.label}: worst gamma", r.worst_plant.tau_ms, r.worst_plant.kappa, mk[0], size),
            (f"{r.label}: worst rise", *r.time.true_at_rise[:2], mk[1], size),
            (f"{r.label}: worst M", *r.time.true_at_overshoot[:2], mk[2], size),
        ]
    plots.plot_band(inp.uset, d / "band.png", syn.scenarios, marks)
    if objective == "time":
        front = [(f.worst_rise_ms, f.worst_overshoot_pct) for f in syn.front]
        pts = [
            ("paper PID", paper.time.true_worst_rise_ms, paper.time.true_worst_overshoot_pct, "r*"),
            (syn.label, mine.time.true_worst_rise_ms, mine.time.true_worst_overshoot_pct, "bs"),
        ]
        plots.plot_tradeoff(front, d / "tradeoff.png", pts)


if __name__ == "__main__":
    sys.exit(main())
