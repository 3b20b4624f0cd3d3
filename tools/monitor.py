#!/usr/bin/env python3
"""Watch a retherm engine (or a replayed log): status changes and every shot's metrics.

A thin wrapper: the tool is retherm.cli.monitor (the console script `retherm-monitor` of an
installed retherm); see `python tools/monitor.py --help`.
"""

import sys

from retherm.cli.monitor import main

if __name__ == "__main__":
    sys.exit(main())
