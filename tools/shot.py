#!/usr/bin/env python3
"""Send one shot to a running retherm engine and print its result (trace to CSV with --out).

A thin wrapper: the tool is retherm.cli.shot (the console script `retherm-shot` of an
installed retherm); see `python tools/shot.py --help`.
"""

import sys

from retherm.cli.shot import main

if __name__ == "__main__":
    sys.exit(main())
