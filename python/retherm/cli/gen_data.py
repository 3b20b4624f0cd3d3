"""Generate synthetic retina data sets following the paper's protocol.

Each data set is a CSV file ``site_NNNN.csv`` with columns
``t_ms,power_mw,delta_t_c`` (1 kHz, 50 samples: 10 ms at 0 mW, then two
20 ms power levels); ``truth.csv`` lists every set's true tau and kappa and
the noise used.  The model and the noise are described in
``retherm.sysid.synthetic`` and docs/sysid.md.

Examples
--------
    python tools/gen_data.py --sets 528 --seed 1 --out out/sysid_data
    python tools/gen_data.py --sets 20 --seed 2 --out /tmp/clean --no-noise

Exit status: 0 written, 2 bad usage (among it an --out that holds an earlier
generation: its sets are replaced whole with --replace, never mixed).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from retherm.outputs import dir_problem
from retherm.sysid import synthetic
from retherm.sysid.io import write_csv


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
    )
    ap.add_argument("--sets", type=int, default=528, help="number of data sets (default 528)")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--out", type=Path, required=True, help="output directory (created)")
    ap.add_argument("--no-noise", action="store_true", help="noise-free records")
    ap.add_argument(
        "--replace", action="store_true", help="remove an earlier generation in --out first (default: refuse it)"
    )
    ap.add_argument(
        "--noise-std",
        type=float,
        default=None,
        help="fixed noise standard deviation in degC (default: relative, see docs)",
    )
    args = ap.parse_args(argv)
    if args.sets < 1:
        ap.error("--sets must be >= 1")
    if args.seed < 0:
        ap.error(f"--seed {args.seed}: must be >= 0")
    if args.noise_std is not None and not (math.isfinite(args.noise_std) and args.noise_std >= 0):
        ap.error(f"--noise-std {args.noise_std}: must be a finite standard deviation >= 0 degC")
    if dir_problem(args.out, "--out"):
        ap.error(dir_problem(args.out, "--out"))
    earlier = sorted(args.out.glob("site_*.csv")) + sorted(args.out.glob("truth.csv")) if args.out.is_dir() else []
    if earlier and not args.replace:
        ap.error(f"--out {args.out}: holds an earlier generation ({len(earlier)} files); --replace replaces it whole")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        for p in earlier:  # the whole earlier set goes: a directory never mixes two generations
            p.unlink()
    except OSError as exc:
        print(f"gen_data: cannot create {args.out}: {exc}", file=sys.stderr)
        return 2
    sites = synthetic.generate(args.sets, args.seed, noise=not args.no_noise, noise_std_c=args.noise_std)
    with (args.out / "truth.csv").open("w") as fh:
        fh.write("name,tau_ms,kappa,p1_mw,p2_mw,noise_std_c,noise_c,noise_d\n")
        for s in sites:
            write_csv(args.out / f"{s.name}.csv", s.t_ms, s.power_mw, s.delta_t_c)
            fh.write(
                f"{s.name}.csv,{s.tau_s * 1e3:.9g},{s.kappa:.9g},{s.p1_mw:.6g},"
                f"{s.p2_mw:.6g},{s.noise_std_c:.6g},{s.noise_c:.6g},{s.noise_d:.6g}\n"
            )
    print(f"wrote {len(sites)} data sets and truth.csv to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
