"""Identify every data set of a directory or of engine logs (ARX, OE, ARMAX, Box-Jenkins).

Reads the CSV files of DIR (columns t_ms,power_mw,delta_t_c; truth.csv is
skipped), or with --lcm-log every finished shot of lcm-logger files (the
engine's trace of each DONE shot, cross-checked against its AOM commands;
faulted and rejected shots are skipped and counted), fits every structure to
every data set, chooses one per set (--select), prints the population
summary (Table 1) beside the paper's and writes everything as JSON.

Exit status: 0 all data sets identified, 1 some failed (the others are in
the JSON; with --lcm-log also a shot whose trace and AOM commands disagree),
2 bad usage or no usable input.

Examples
--------
    python tools/identify.py out/sysid_data --out models.json
    python tools/identify.py out/sysid_data --out models.json --select bj --plots out/figs
    python tools/identify.py lab/ --out m.json --ic estimate --columns t=time_ms,u=p_mw,y=dt_c
    python tools/identify.py --lcm-log logs/retherm-*.lcmlog --out models.json --select bj
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import retherm.sysid as sid
from retherm.outputs import dir_problem, file_problem
from retherm.sysid import models_file
from retherm.sysid.polynomial import Orders

if TYPE_CHECKING:
    from retherm.sysid.io import Dataset
    from retherm.sysid.lcmlog import LogReadResult

__all__ = ["main", "build_parser"]


@dataclass
class Request:
    """What the command line asks for, checked: structures, their orders, CSV columns."""

    structures: list[str]
    orders: dict[str, dict[str, int]]
    columns: dict[str, str] | None


@dataclass
class Inputs:
    """The data sets read from DIR or from engine logs, and what could not be read."""

    datasets: list[Dataset]
    read_errors: dict[str, str]
    source: str
    logs: LogReadResult | None = None  # with --lcm-log


def _columns(text: str | None) -> dict[str, str] | None:
    if not text:
        return None
    out = {}
    for part in text.split(","):
        key, _, val = part.partition("=")
        if key not in ("t", "u", "y", "y_abs") or not val:
            raise ValueError(
                f"bad --columns entry {part!r}; expected t=NAME,u=NAME,y=NAME (or y_abs=NAME for an"
                " absolute temperature)"
            )
        out[key] = val
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``identify``."""
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    ap.add_argument("dir", type=Path, nargs="?", help="directory of CSV data sets (or give --lcm-log)")
    ap.add_argument(
        "--lcm-log",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="lcm-logger files of the engine: one data set per DONE shot (instead of DIR)",
    )
    ap.add_argument("--out", type=Path, default=Path("models.json"), help="JSON output (default models.json)")
    ap.add_argument(
        "--structures", default="arx,oe,armax,bj", help="comma-separated structures (default arx,oe,armax,bj)"
    )
    ap.add_argument(
        "--select",
        default="best",
        help="'best' (highest BFR per set), 'aic' (lowest AIC) or a structure for all (paper: bj)",
    )
    ap.add_argument("--plots", type=Path, default=None, help="write Figs. 3-5 as PNG here")
    ap.add_argument(
        "--ic",
        choices=("zero", "estimate", "exclude"),
        default="zero",
        help="initial state: zero (records start at rest, default), estimate, or exclude (ARX only: the"
        " regression starts after the first max(na, nb+nk-1) samples, as MATLAB's arx)",
    )
    for o in Orders._fields:
        ap.add_argument(f"--{o}", type=int, default=None, help=f"order {o} for every structure that has it")
    ap.add_argument(
        "--max-tau-rel-std",
        type=float,
        default=sid.estimate.DEFAULT_MAX_TAU_REL_STD,
        help="flag models with std(tau)/tau above this (default %(default)s)",
    )
    ap.add_argument(
        "--correlation",
        choices=("york", "deming", "ols"),
        default="york",
        help="fit of kappa = a tau + b reported at top level (default york)",
    )
    ap.add_argument(
        "--band-coverage", type=float, default=1.0, help="fraction of sites inside the correlation band (default 1.0)"
    )
    ap.add_argument(
        "--columns",
        default=None,
        help="column names, e.g. t=time_ms,u=power_mw,y=delta_t_c (y_abs=NAME: absolute temperature)",
    )
    ap.add_argument("--pattern", default=None, help="file glob in DIR (default *.csv)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def _check(ap: argparse.ArgumentParser, args: argparse.Namespace) -> Request:
    """The checked request; bad usage ends in ``ap.error`` (exit 2)."""
    if (args.dir is None) == (args.lcm_log is None):
        ap.error("give exactly one of DIR and --lcm-log FILE [FILE ...]")
    if args.lcm_log and (args.columns or args.pattern):
        ap.error("--columns and --pattern apply to the CSV files of DIR, not to --lcm-log")
    structures = [s.strip().lower() for s in args.structures.split(",") if s.strip()]
    bad = [s for s in structures if s not in sid.STRUCTURES]
    if not structures or bad:
        ap.error(f"unknown structure(s) {bad}; choose from {sorted(sid.STRUCTURES)}")
    if args.select not in ("best", "aic") and args.select not in structures:
        ap.error(f"--select must be 'best', 'aic' or one of {structures}")
    if not 0 < args.band_coverage <= 1:
        ap.error("--band-coverage must be in (0, 1]")
    if not (math.isfinite(args.max_tau_rel_std) and args.max_tau_rel_std > 0):
        ap.error(f"--max-tau-rel-std {args.max_tau_rel_std}: must be a finite ratio > 0")
    if args.pattern and (Path(args.pattern).is_absolute() or ".." in Path(args.pattern).parts):
        ap.error(f"--pattern {args.pattern!r}: must be a file glob inside DIR (e.g. 'site_*.csv')")
    problem = _output_problem(args)
    if problem:
        ap.error(problem)
    try:
        columns = _columns(args.columns)
    except ValueError as exc:
        ap.error(str(exc))
    given = {o: getattr(args, o) for o in Orders._fields if getattr(args, o) is not None}
    orders = {st: {o: v for o, v in given.items() if o in sid.STRUCTURES[st]} for st in structures}
    try:
        for st in structures:
            sid.estimate.check_ic(args.ic, sid.make_orders(st, **orders[st]), st)
    except ValueError as exc:
        ap.error(str(exc))
    return Request(structures, orders, columns)


def _output_problem(args: argparse.Namespace) -> str:
    """Why --out or --plots cannot take what identify writes ('' if they can): checked before any
    fitting, so that nothing is computed for nothing and no input is written over."""
    out = args.out
    if out.is_dir():
        return file_problem(out, "--out")
    inputs = [Path(p) for p in args.lcm_log or []]
    if args.dir is not None and args.dir.is_dir():
        inputs += [p for p in args.dir.glob(args.pattern or "*.csv") if p.is_file()]
    if out.exists() and any(out.resolve() == p.resolve() for p in inputs):
        return f"--out {out}: is one of the input data sets (give another file)"
    if (
        out.exists() and out.stat().st_size > 0 and not models_file.is_models_file(out)
    ):  # an empty file holds nothing to lose
        return f"--out {out}: exists and is not a models file identify wrote (give another file)"
    return file_problem(out, "--out") or dir_problem(args.plots, "--plots")


def _read(args: argparse.Namespace, req: Request) -> Inputs | None:
    """The data sets of DIR or of the logs; None (after saying why) when there are none to read."""
    if args.lcm_log:
        from retherm.sysid import lcmlog

        try:
            logs = lcmlog.read_logs(args.lcm_log, progress=not args.no_progress)
        except sid.DataFormatError as exc:
            print(f"identify: {exc}", file=sys.stderr)
            return None
        for msg in [*logs.messages, *logs.damage]:
            print(f"identify: {msg}", file=sys.stderr)
        print(f"identify: {logs.summary()}")
        return Inputs(logs.datasets, logs.errors, " ".join(map(str, args.lcm_log)), logs)
    if not args.dir.is_dir():
        print(f"identify: {args.dir}: not a directory", file=sys.stderr)
        return None
    datasets, read_errors = sid.read_directory(args.dir, args.pattern or "*.csv", req.columns)
    for msg in read_errors.values():
        print(f"identify: skipped {msg}", file=sys.stderr)
    return Inputs(datasets, read_errors, str(args.dir))


def _print_failures(res: sid.BatchResult) -> None:
    for s in res.sets:
        if s.model is None:
            print(f"identify: failed {s.name}: {'; '.join(s.errors.values())}", file=sys.stderr)
        else:
            for st, msg in s.errors.items():
                print(f"identify: {st} failed: {msg}", file=sys.stderr)


def _print_summary(doc: dict, select: str) -> None:
    """Table 1 (with and without the flagged models) and the correlation, beside the paper's."""
    summ = doc["summary"]
    label = {"best": "best BFR", "aic": "lowest AIC"}.get(select, select)
    print(
        sid.format_table1(
            doc["summary_including_flagged"], f"Table 1, all models ({label}; chosen {summ['structure_counts']})"
        )
    )
    print(sid.format_table1(summ, f"Table 1, flagged models excluded ({summ['n_flagged']} flagged)"))
    c = doc["correlation"]
    if c.get("slope_per_s") is not None:
        p = c["paper"]
        print(
            f"kappa = {c['slope_per_s']:.2f} / s * tau + {c['intercept']:.3f} +- {c['band']:.2f}"
            f"  ({c['method']}, n = {c['n']}; OLS: {c['fits']['ols']['slope_per_s']:.2f}, "
            f"{c['fits']['ols']['intercept']:.3f})   paper: {p['slope_per_s']} * tau + "
            f"{p['intercept']} +- {p['band']}"
        )


def main(argv: list[str] | None = None) -> int:
    """Run ``identify``; returns the exit status (see the module doc)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    req = _check(ap, args)
    inputs = _read(args, req)
    if inputs is None:
        return 2
    if not inputs.datasets:
        print(f"identify: no usable data set in {inputs.source}", file=sys.stderr)
        return 2
    res = sid.identify_many(
        inputs.datasets,
        req.structures,
        args.select,
        orders=req.orders,
        ic=args.ic,
        max_tau_rel_std=args.max_tau_rel_std,
        progress=not args.no_progress,
        read_errors=inputs.read_errors,
        correlation_method=args.correlation,
        band_coverage=args.band_coverage,
    )
    _print_failures(res)
    if not res.chosen_models:
        print("identify: no data set could be identified", file=sys.stderr)
        return 2
    doc = res.to_dict()
    if inputs.logs is not None:
        doc["lcm_logs"] = inputs.logs.to_dict()
    try:
        models_file.write(args.out, doc)
    except OSError as exc:
        print(f"identify: cannot write {args.out}: {exc}", file=sys.stderr)
        return 1
    _print_summary(doc, args.select)
    if args.plots:
        from retherm.sysid import plots

        try:
            for p in plots.write_all(res, inputs.datasets, args.plots):
                print(f"wrote {p}")
        except OSError as exc:
            print(f"identify: cannot write the plots to {args.plots}: {exc} ({args.out} is written)", file=sys.stderr)
            return 1
    print(f"wrote {args.out} ({len(res.chosen_models)} models, {len(res.failed)} failed)")
    return 1 if res.failed else 0


if __name__ == "__main__":
    sys.exit(main())
