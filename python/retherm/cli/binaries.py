"""``retherm-engine`` and ``retherm-plant`` on PATH for an installed retherm.

The C++ executables live in the package (``retherm/bin``, see
:func:`retherm.processes.executable`); these console scripts replace
themselves with them (``exec``: same process, same signals, same exit code),
so that ``retherm-engine --config FILE --check`` works as ``build/retherm-engine``
does in a checkout. PATH is not searched here (it would find the script itself).
"""

from __future__ import annotations

import os
import sys

from retherm.processes import executable


def _exec(name: str) -> int:
    try:
        path = executable(name, use_path=False)
    except FileNotFoundError as e:
        print(f"{name}: {e}", file=sys.stderr)
        return 127
    os.execv(path, [str(path), *sys.argv[1:]])
    return 127  # not reached


def engine() -> int:
    """Run the installed retherm-engine with this command line."""
    return _exec("retherm-engine")


def plant() -> int:
    """Run the installed retherm-plant with this command line."""
    return _exec("retherm-plant")
