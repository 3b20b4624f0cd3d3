"""Output files of the tools: checked before the work that fills them, written
whole or not at all.

A tool that computes for minutes, or fires a laser, first asks
:func:`file_problem` whether its output can be written, and then writes it with
:func:`write_text_atomically` (a temporary file in the same directory renamed
over the target: a reader, or a crash, never sees half a file, and the
temporary file does not stay behind when the write fails).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["dir_problem", "file_problem", "write_text_atomically"]


def file_problem(path: Path | str, option: str) -> str:
    """Why a file cannot be written at `path` ('' if it can): a directory, or a
    place whose nearest existing ancestor is not a writable directory (the
    directories in between are created by the write)."""
    path = Path(path)
    if str(path) in ("", "."):
        return f"{option}: empty path"
    if path.is_dir():
        return f"{option} {path}: is a directory (give the file's name)"
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        return f"{option} {path}: cannot be created ({parent} is not a writable directory)"
    return ""


def dir_problem(path: Path | str | None, option: str) -> str:
    """Why `path` cannot be the output directory of `option` ('' if it can, or if none is given):
    it exists and is not a directory."""
    if path is None or not Path(path).exists() or Path(path).is_dir():
        return ""
    return f"{option} {path}: exists and is not a directory"


def write_text_atomically(path: Path | str, text: str, mode: int = 0o644) -> Path:
    """Write `text` to `path` through a temporary file in the same directory
    and a rename (creating the missing directories)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
