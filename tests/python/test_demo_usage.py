"""The demo (tools/demo.py, and retherm-demo's module) refuses a bad command line before its first stage (exit 2,
the option named), instead of minutes into the run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--lcm-url", "udpm://239.255.1.1:7667?ttl=1"], "must set ttl=0"),
        (["--time-config", "nonexistent.toml"], "--time-config nonexistent.toml"),
        (["--sets", "1"], "--sets 1"),
        (["--duration-ms", "nan"], "--duration-ms nan"),
        (["--campaign-sites", "-1"], "--campaign-sites"),
    ],
)
@pytest.mark.parametrize("entry", [["tools/demo.py"], ["-m", "retherm.workflows.demo"]])
def test_demo_refuses_bad_usage_before_any_stage(tmp_path, argv, message, entry):
    out = tmp_path / "demo"
    r = subprocess.run(
        [sys.executable, *(str(ROOT / e) if e.endswith(".py") else e for e in entry), "--out", str(out), *argv],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert "=== 1/5" not in r.stdout and not out.exists()  # no stage ran, nothing was written
