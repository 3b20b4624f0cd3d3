#!/usr/bin/env python3
"""Generate synthetic retina data sets following the paper's protocol.

A thin wrapper: the tool is retherm.cli.gen_data (the console script `retherm-gen-data` of an
installed retherm); see `python tools/gen_data.py --help`.
"""

import sys

from retherm.cli.gen_data import main

if __name__ == "__main__":
    sys.exit(main())
