"""What a report needs so that anyone can rerun it: versions, machine, hashes."""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import retherm


def sha256_file(path: Path | str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def git_revision(repo: Path) -> str:
    """`git describe --always --dirty` of the checkout, or '' outside one."""
    try:
        r = subprocess.run(
            ["git", "-C", str(repo), "describe", "--always", "--dirty"], capture_output=True, text=True, timeout=10
        )
        return r.stdout.strip() if r.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def versions() -> dict[str, str]:
    out = {"retherm": retherm.__version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "control", "lcm", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def machine() -> dict[str, str | int]:
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_gb = 0.0
    try:
        mem_gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        pass
    try:
        osname = platform.freedesktop_os_release().get("PRETTY_NAME", platform.system())
    except OSError:
        osname = platform.system()
    return {
        "host": platform.node(),
        "os": osname,
        "kernel": platform.release(),
        "cpu": cpu,
        "cpus": os.cpu_count() or 0,
        "memory_gb": round(mem_gb, 1),
    }


def now_utc() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
