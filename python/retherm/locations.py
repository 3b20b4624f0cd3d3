"""Where retherm runs from: a source checkout, or an installed package.

The package never guesses a checkout from a file's position alone:
:func:`checkout` names the source tree only when the imported package *is*
that tree's ``python/retherm`` (the tree's ``pyproject.toml`` and
``CMakeLists.txt`` beside it). Installed from a wheel there is no checkout, and
tools that write by default (campaign reports, the synthesised config, the
demo's output) write under the current directory instead
(:func:`output_root`).
"""

from __future__ import annotations

import functools
from pathlib import Path

__all__ = ["PACKAGE_DIR", "checkout", "output_root"]

#: the directory of the imported ``retherm`` package
PACKAGE_DIR = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def checkout() -> Path | None:
    """The root of the source checkout the package is imported from, or None.

    A checkout is recognised by its layout: the package is ``<root>/python/retherm``
    and ``<root>`` holds ``pyproject.toml`` (of the project ``retherm``) and
    ``CMakeLists.txt``.
    """
    root = PACKAGE_DIR.parent.parent
    if PACKAGE_DIR.parent.name != "python" or not (root / "CMakeLists.txt").is_file():
        return None
    try:
        text = (root / "pyproject.toml").read_text()
    except OSError:
        return None
    return root if 'name = "retherm"' in text else None


def output_root() -> Path:
    """Where outputs go by default: the checkout's root in a checkout (``reports/``,
    ``out/``, ``config/`` as documented), else the current directory."""
    return checkout() or Path.cwd()
