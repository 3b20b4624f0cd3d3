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


def random_lcm_url() -> str:
    """A udpm URL on a test-only group and a random port, ttl=0 (never leaves the host)."""
    port = random.SystemRandom().randint(20000, 60000)
    return f"udpm://239.255.76.68:{port}?ttl=0"


@pytest.fixture()
def lcm_url() -> str:
    """A udpm URL on a test-only group and port, ttl=0 (never leaves the host).

    Each test gets its own port so that tests running in parallel under ctest
    do not hear each other.
    """
    return random_lcm_url()


@pytest.fixture()
def config(tmp_path):
    """The paper's config for process tests: see :func:`write_test_config`."""
    return write_test_config(tmp_path / "config_test.toml")


def write_test_config(path: Path, source: str = "paper_pid.toml") -> Path:
    """Write a shipped config (config/`source`, the paper's by default) with a
    20 ms OA timeout instead of 2 ms and a 50 ms step-gap limit instead of 5 ms
    to `path`.

    On this shared 2-core VM without a real-time kernel, host stalls of several
    ms happen (docs/performance.md measured up to 100 ms) and the shipped
    limits then, rightly, fault the shot. Tests that need a shot to finish must
    not depend on the host being quiet; the limits themselves are tested with
    the shipped values in test_plant_dies_mid_shot_engine_faults_with_laser_off
    and in the C++ tests.
    """
    text = (REPO / "config" / source).read_text()
    assert "oa_timeout_ms = 2.0" in text and "step_gap_max_ms = 5.0" in text
    path.write_text(text.replace("oa_timeout_ms = 2.0", "oa_timeout_ms = 20.0")
                    .replace("step_gap_max_ms = 5.0", "step_gap_max_ms = 50.0"))
    return path


# Faults that a host stall of this VM can cause on a healthy shot (the probe
# silent beyond the OA timeout, or the loop late): a test that needs a shot to
# finish repeats it then, rather than loosening what it checks.
HOST_STALL_FAULTS = ("oa_timeout", "deadline")


def shot_despite_host_stalls(client, aim_c, duration_ms, attempts=3, outcomes=None, **kw):
    """client.shot(...), repeated (after a RESET) while a host stall faulted it;
    every attempt's outcome is appended to `outcomes` if given."""
    import time

    for i in range(attempts):
        out = client.shot(aim_c, duration_ms=duration_ms, **kw)
        if outcomes is not None:
            outcomes.append(out)
        if not (out.outcome == "FAULT" and out.fault in HOST_STALL_FAULTS) or i == attempts - 1:
            return out
        client.reset()
        time.sleep(0.2)
    return out
