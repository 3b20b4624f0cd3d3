#!/usr/bin/env python3
"""Start the engine and a simulated plant over LCM, run until Ctrl-C, stop them cleanly.

It checks the host first and refuses an unfit one (`--allow-unfit-host` runs anyway, e.g. on a VM).

A thin wrapper: the tool is retherm.cli.launch (the console script `retherm-launch` of an
installed retherm); see `python tools/launch.py --help`.
"""

import sys

from retherm.cli.launch import main

if __name__ == "__main__":
    sys.exit(main())
