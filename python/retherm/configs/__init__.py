"""The shipped engine configs (``config/*.toml`` of the repository), wherever retherm runs from.

Installed from a wheel, the configs are package data next to this module
(``retherm/configs/*.toml``, put there by the wheel's CMake install rules); in a
source checkout they are the checkout's ``config/`` directory, where
``tools/synth.py`` writes its designs. :func:`config_path` is what the tools'
defaults use::

    >>> from retherm import configs
    >>> configs.config_path("paper_pid.toml")  # doctest: +SKIP
    PosixPath('.../config/paper_pid.toml')
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from retherm.locations import checkout

__all__ = ["PAPER_PID", "MODEL_BASED", "config_dir", "config_path", "names"]

#: the paper's PID, the default config of the engine's tools
PAPER_PID = "paper_pid.toml"
#: the model-based controller with the paper's PID as its fallback
MODEL_BASED = "model_based.toml"


def _package_dir() -> Path:
    return Path(str(resources.files(__name__)))


def config_dir() -> Path:
    """The directory of the shipped configs: the installed package data if it
    holds any, else the checkout's ``config/``.

    Raises
    ------
    FileNotFoundError
        Neither exists (a package copied without its data, outside a checkout).
    """
    here = _package_dir()
    if any(here.glob("*.toml")):
        return here
    root = checkout()
    if root is not None and (root / "config").is_dir():
        return root / "config"
    raise FileNotFoundError(
        f"no shipped configs: {here} holds no *.toml and retherm is not imported from a checkout"
        " (reinstall the wheel, or pass the config file explicitly)"
    )


def config_path(name: str) -> Path:
    """The shipped config `name` (e.g. ``"paper_pid.toml"``).

    Raises
    ------
    FileNotFoundError
        No such shipped config (the message lists those there are).
    """
    d = config_dir()
    path = d / name
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such shipped config (there are: {', '.join(names()) or 'none'})")
    return path


def names() -> list[str]:
    """The file names of the shipped configs, sorted."""
    return sorted(p.name for p in config_dir().glob("*.toml"))
