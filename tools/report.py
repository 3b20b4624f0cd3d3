#!/usr/bin/env python3
"""The report of a campaign directory: see `python tools/report.py --help` (retherm.campaign.report)."""

import sys

from retherm.campaign.report import main

if __name__ == "__main__":
    sys.exit(main())
