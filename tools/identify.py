#!/usr/bin/env python3
"""Identify every data set of a directory (ARX, OE, ARMAX, Box-Jenkins).

Reads the CSV files of DIR (columns t_ms,power_mw,delta_t_c; truth.csv is
skipped), fits every structure to every data set, chooses one per set
(--select), prints the population summary (Table 1) beside the paper's and
writes everything as JSON.

Exit status: 0 all data sets identified, 1 some failed (the others are in
the JSON), 2 bad usage or no usable input.

Examples
--------
    python tools/identify.py out/sysid_data --out models.json
    python tools/identify.py out/sysid_data --out models.json --select bj --plots out/figs
    python tools/identify.py lab/ --out m.json --ic estimate --columns t=time_ms,u=p_mw,y=dt_c
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import retherm.sysid as sid
from retherm.sysid.polynomial import Orders


def _columns(text: str | None) -> dict[str, str] | None:
    if not text:
        return None
    out = {}
    for part in text.split(","):
        key, _, val = part.partition("=")
        if key not in ("t", "u", "y", "y_abs") or not val:
            raise ValueError(f"bad --columns entry {part!r}; expected t=NAME,u=NAME,y=NAME (or y_abs=NAME for an"
                             " absolute temperature)")
        out[key] = val
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    ap.add_argument("dir", type=Path, help="directory of CSV data sets")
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
        choices=("zero", "estimate"),
        default="zero",
        help="initial state: zero (records start at rest, default) or estimate",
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
    ap.add_argument("--columns", default=None,
                    help="column names, e.g. t=time_ms,u=power_mw,y=delta_t_c (y_abs=NAME: absolute temperature)")
    ap.add_argument("--pattern", default="*.csv", help="file glob (default *.csv)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    structures = [s.strip().lower() for s in args.structures.split(",") if s.strip()]
    bad = [s for s in structures if s not in sid.STRUCTURES]
    if not structures or bad:
        ap.error(f"unknown structure(s) {bad}; choose from {sorted(sid.STRUCTURES)}")
    if args.select not in ("best", "aic") and args.select not in structures:
        ap.error(f"--select must be 'best', 'aic' or one of {structures}")
    if not 0 < args.band_coverage <= 1:
        ap.error("--band-coverage must be in (0, 1]")
    try:
        columns = _columns(args.columns)
    except ValueError as exc:
        ap.error(str(exc))
    given = {o: getattr(args, o) for o in Orders._fields if getattr(args, o) is not None}
    orders = {st: {o: v for o, v in given.items() if o in sid.STRUCTURES[st]} for st in structures}
    try:
        for st in structures:
            sid.make_orders(st, **orders[st])
    except ValueError as exc:
        ap.error(str(exc))
    if not args.dir.is_dir():
        print(f"identify: {args.dir}: not a directory", file=sys.stderr)
        return 2
    datasets, read_errors = sid.read_directory(args.dir, args.pattern, columns)
    for msg in read_errors.values():
        print(f"identify: skipped {msg}", file=sys.stderr)
    if not datasets:
        print(f"identify: no usable data set in {args.dir}", file=sys.stderr)
        return 2
    res = sid.identify_many(
        datasets,
        structures,
        args.select,
        orders=orders,
        ic=args.ic,
        max_tau_rel_std=args.max_tau_rel_std,
        progress=not args.no_progress,
        read_errors=read_errors,
        correlation_method=args.correlation,
        band_coverage=args.band_coverage,
    )
    for s in res.sets:
        if s.model is None:
            print(f"identify: failed {s.name}: {'; '.join(s.errors.values())}", file=sys.stderr)
        else:
            for st, msg in s.errors.items():
                print(f"identify: {st} failed: {msg}", file=sys.stderr)
    if not res.chosen_models:
        print("identify: no data set could be identified", file=sys.stderr)
        return 2
    doc = res.to_dict()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1, allow_nan=False, default=_jsonable))
    summ = doc["summary"]
    label = {"best": "best BFR", "aic": "lowest AIC"}.get(args.select, args.select)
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
    if args.plots:
        from retherm.sysid import plots

        for p in plots.write_all(res, datasets, args.plots):
            print(f"wrote {p}")
    print(f"wrote {args.out} ({len(res.chosen_models)} models, {len(res.failed)} failed)")
    return 1 if res.failed else 0


def _jsonable(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


if __name__ == "__main__":
    sys.exit(main())
