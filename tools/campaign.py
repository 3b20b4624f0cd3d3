#!/usr/bin/env python3
"""Treatment campaigns: see `python tools/campaign.py --help` (retherm.campaign.cli)."""

import sys

from retherm.campaign.cli import main

if __name__ == "__main__":
    sys.exit(main())
