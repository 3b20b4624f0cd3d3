"""Where the package finds its executables and configs, the one version, and the tools of tools/
being thin wrappers over the package's modules (in the checkout; the installed wheel is
test_wheel_install.py's)."""

import os
import re
import runpy
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import retherm
from retherm import configs, locations, processes

REPO = Path(__file__).resolve().parents[2]
TOOLS = {
    "launch": "retherm.cli.launch",
    "check_host": "retherm.cli.check_host",
    "shot": "retherm.cli.shot",
    "monitor": "retherm.cli.monitor",
    "gen_data": "retherm.cli.gen_data",
    "identify": "retherm.sysid.cli",
    "synth": "retherm.synthesis.cli",
    "campaign": "retherm.campaign.cli",
    "report": "retherm.campaign.report",
    "console": "retherm.console.cli",
}


def test_the_checkout_is_recognised_by_its_layout():
    assert locations.checkout() == REPO
    assert locations.output_root() == REPO
    assert processes.REPO == REPO


def test_configs_of_the_checkout():
    assert configs.config_dir() == REPO / "config"
    assert configs.config_path(configs.PAPER_PID) == REPO / "config" / "paper_pid.toml"
    assert set(configs.names()) >= {"paper_pid.toml", "model_based.toml", "controller.toml", "controller_time.toml"}
    with pytest.raises(FileNotFoundError, match=r"nope\.toml: no such shipped config \(there are: .*paper_pid"):
        configs.config_path("nope.toml")


def _fake_bin(d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    for name in processes.EXECUTABLES:
        p = d / name
        p.write_text("#!/bin/sh\nexit 0\n")
        p.chmod(p.stat().st_mode | stat.S_IXUSR)
    return d


def test_an_explicit_directory_is_the_only_one_searched(tmp_path, monkeypatch):
    monkeypatch.delenv(processes.BIN_DIR_ENV, raising=False)
    monkeypatch.delenv(processes.BUILD_DIR_ENV, raising=False)
    a, b, c = _fake_bin(tmp_path / "a"), _fake_bin(tmp_path / "b"), _fake_bin(tmp_path / "c")
    monkeypatch.setenv(processes.BUILD_DIR_ENV, str(c))
    assert processes.executable("retherm-engine") == c / "retherm-engine"
    monkeypatch.setenv(processes.BIN_DIR_ENV, str(b))  # RETHERM_BIN_DIR before RETHERM_BUILD_DIR
    assert processes.executable("retherm-engine") == b / "retherm-engine"
    assert processes.executable("retherm-plant", bin_dir=a) == a / "retherm-plant"  # the argument before both
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv("PATH", f"{a}{os.pathsep}{os.environ['PATH']}")  # never a fallback for a named directory
    with pytest.raises(FileNotFoundError, match=f"{empty} \\(bin_dir\\)"):
        processes.executable("retherm-engine", bin_dir=empty)


def test_without_one_the_package_then_the_checkout_build_then_path(tmp_path, monkeypatch):
    monkeypatch.delenv(processes.BIN_DIR_ENV, raising=False)
    monkeypatch.delenv(processes.BUILD_DIR_ENV, raising=False)
    dirs = processes.executable_dirs()
    assert dirs == [(processes.PACKAGE_BIN_DIR, "installed with the package"), (REPO / "build", "the checkout's build")]
    assert processes.PACKAGE_BIN_DIR == Path(retherm.__file__).resolve().parent / "bin"
    on_path = _fake_bin(tmp_path / "path")
    monkeypatch.setenv("PATH", str(on_path))
    monkeypatch.setattr(processes, "PACKAGE_BIN_DIR", tmp_path / "no-package-bin")
    monkeypatch.setattr(processes, "checkout", lambda: None)
    assert processes.executable("retherm-engine") == on_path / "retherm-engine"
    with pytest.raises(FileNotFoundError, match="no-package-bin"):
        processes.executable("retherm-engine", use_path=False)


def test_one_version():
    text = (REPO / "python" / "retherm" / "_version.py").read_text()
    version = re.search(r'^__version__ = "(\d+\.\d+\.\d+)"$', text, re.M).group(1)
    assert retherm.__version__ == version
    assert retherm._core.__version__ == version  # CMake's PROJECT_VERSION, parsed from the same file
    pyproject = (REPO / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in pyproject and 'input = "python/retherm/_version.py"' in pyproject
    assert not re.search(r"^version *=", pyproject, re.M)
    assert re.search(r"project\(retherm VERSION \$\{_retherm_version\}", (REPO / "CMakeLists.txt").read_text())


@pytest.mark.parametrize(("tool", "module"), sorted(TOOLS.items()))
def test_the_tools_are_thin_wrappers(tool, module):
    ns = runpy.run_path(str(REPO / "tools" / f"{tool}.py"), run_name="not_main")
    assert ns["main"] is sys.modules[module].main
    assert len((REPO / "tools" / f"{tool}.py").read_text().splitlines()) < 25


@pytest.mark.parametrize("module", sorted(set(TOOLS.values())))
def test_every_tool_runs_as_a_module(module):
    r = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "usage:" in r.stdout, r.stderr
