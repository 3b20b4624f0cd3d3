#!/usr/bin/env python3
"""The operator console: the engine live in a web page (prints the URL to open, with its access token).

A thin wrapper: the tool is retherm.console.cli (the console script `retherm-console` of an
installed retherm); see `python tools/console.py --help`.
"""

import sys

from retherm.console.cli import main

if __name__ == "__main__":
    sys.exit(main())
