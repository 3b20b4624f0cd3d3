#!/usr/bin/env python3
"""Identify every data set of a directory or of engine logs (ARX, OE, ARMAX, Box-Jenkins).

A thin wrapper: the tool is retherm.sysid.cli (the console script `retherm-identify` of an
installed retherm); see `python tools/identify.py --help`.
"""

import sys

from retherm.sysid.cli import main

if __name__ == "__main__":
    sys.exit(main())
