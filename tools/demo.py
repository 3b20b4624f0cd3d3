#!/usr/bin/env python3
"""The main job (`make demo`): retherm.workflows.demo, the same as ``retherm-demo``; see its --help."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from retherm.workflows.demo import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
