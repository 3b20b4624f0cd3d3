"""``retherm-report`` / ``python -m retherm.campaign.report`` / ``tools/report.py``: the report of a campaign."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from retherm.campaign.store import CampaignFormatError

from .build import write_report
from .inputs import ReportInputError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="report",
        description=sys.modules[__package__].__doc__.split("\n\n")[0],
        epilog="Exit status: 0 the report was written, 2 bad input.",
    )
    ap.add_argument("dir", type=Path, help="campaign directory (tools/campaign.py --out)")
    ap.add_argument(
        "--models",
        type=Path,
        default=None,
        help="models file of tools/identify.py for Table 1 (default: the campaign's own, if any)",
    )
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        md, page = write_report(args.dir, args.models)
    except (CampaignFormatError, ReportInputError) as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. DIR/figures a file, DIR/report.md a directory, a read-only DIR
        print(f"report: cannot write the report in {args.dir}: {exc}", file=sys.stderr)
        return 2
    print(f"report: {md}\n        {page} ({time.perf_counter() - t0:.1f} s)")
    return 0
