#!/usr/bin/env python3
"""Is this host fit to treat? Checks its real-time configuration and measures its stalls (cyclictest and an
LCM probe stream), projects the share of shots a stall would fault, says fit or unfit.

A thin wrapper: the tool is retherm.cli.check_host (the console script `retherm-check-host` of an
installed retherm); see `python tools/check_host.py --help`.
"""

import sys

from retherm.cli.check_host import main

if __name__ == "__main__":
    sys.exit(main())
