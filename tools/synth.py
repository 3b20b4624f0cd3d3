#!/usr/bin/env python3
"""Robust fixed-structure H-infinity PID synthesis; writes the engine's controller config.

Examples::

    python tools/synth.py                                  # -> config/controller.toml
    python tools/synth.py --models models.json --plots out/synth
    python tools/synth.py --objective time --out config/controller_time.toml --plots out/synth

See docs/synthesis.md.  Exit codes: 0 accepted, 1 acceptance failed, 2 bad usage or input.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))

from retherm.synthesis.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(root=ROOT))
