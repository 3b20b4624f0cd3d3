"""Shared fixtures: the build directory, free multicast ports for LCM tests."""

from __future__ import annotations

import os
import random
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def build_dir() -> Path:
    d = Path(os.environ.get("RETHERM_BUILD_DIR", REPO / "build"))
    if not (d / "retherm-engine").exists():
        pytest.fail(f"{d}/retherm-engine not built: run `make build`")
    return d


@pytest.fixture()
def lcm_url() -> str:
    """A udpm URL on a test-only group and port, ttl=0 (never leaves the host).

    Each test gets its own port so that tests running in parallel under ctest
    do not hear each other.
    """
    port = random.SystemRandom().randint(20000, 60000)
    return f"udpm://239.255.76.68:{port}?ttl=0"
