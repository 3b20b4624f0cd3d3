"""The wheel needs no checkout (issue 11): built from this checkout, installed in a
fresh virtual environment, and run from a directory outside the checkout with
nothing of the checkout on the path: one shot over LCM through retherm-launch
(the engine and plant installed in the package) and retherm-shot, a simulated
campaign and a synthesis on the shipped configs (package data), every console
script's --help.

The wheel is built with the project's interpreter and no build isolation
(offline, and the CMake build directory of the checkout, ``build/<wheel tag>``
of pyproject.toml, is reused: an unchanged tree rebuilds in seconds). The fresh
venv gets the wheel's dependencies from the project's venv through a .pth line
(``--system-site-packages`` would give the system's site-packages, not the
venv's), and pip installs the wheel with ``--no-index``: the dependencies it
declares must be satisfied there, nothing is downloaded. Not named *_lcm: the
sanitizer builds do not rerun it.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import sysconfig
import threading
import time
from pathlib import Path

import pytest
from conftest import HOST_STALL_FAULTS, random_lcm_url, write_test_config
from witnessed import measure

REPO = Path(__file__).resolve().parents[2]
SCRIPTS = (
    "retherm-launch",
    "retherm-shot",
    "retherm-monitor",
    "retherm-gen-data",
    "retherm-identify",
    "retherm-synth",
    "retherm-campaign",
    "retherm-report",
    "retherm-console",
    "retherm-engine",
    "retherm-plant",
)
BUILD_TIMEOUT_S = 480  # a cold build of the core, the apps and _core on 2 busy cores takes 1-3 min


def _version() -> str:
    text = (REPO / "python" / "retherm" / "_version.py").read_text()
    return re.search(r'^__version__ = "([^"]+)"', text, re.M).group(1)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    dist = tmp_path_factory.mktemp("dist")
    (REPO / "build").mkdir(exist_ok=True)
    # 2 cores shared with the other tests (ctest -j 2): two compile jobs at the lowest priority, so that the
    # LCM tests running beside a cold build (their clients, lcm-logger) are not starved
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["CMAKE_BUILD_PARALLEL_LEVEL"] = "2"
    t0 = time.monotonic()
    with open(REPO / "build" / "wheel-build.lock", "w") as lock:  # one build at a time in the build directory
        fcntl.flock(lock, fcntl.LOCK_EX)
        r = subprocess.run(
            [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--disable-pip-version-check"]
            + ["-w", str(dist), str(REPO)],
            capture_output=True,
            text=True,
            env=env,
            timeout=BUILD_TIMEOUT_S,
            preexec_fn=lambda: os.nice(19),
        )
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    wheels = list(dist.glob("retherm-*.whl"))
    assert len(wheels) == 1, wheels
    print(f"wheel {wheels[0].name} built in {time.monotonic() - t0:.1f} s")
    return wheels[0]


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed; its bin/."""
    root = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", str(root)], check=True, timeout=120)
    py = root / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}  # the project venv's
    (Path(site) / "retherm-test-deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    r = subprocess.run(
        [str(py), "-m", "pip", "install", "--no-index", "--disable-pip-version-check", str(wheel)],
        capture_output=True,
        text=True,
        env=_clean_env(root / "bin"),
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return root / "bin"


def _clean_env(bin_dir: Path) -> dict[str, str]:
    """The environment of a user of the installed package: nothing of the checkout."""
    env = {
        k: v for k, v in os.environ.items() if not k.startswith("RETHERM_") and k not in ("PYTHONPATH", "PYTHONHOME")
    }
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONNOUSERSITE"] = "1"
    env["VIRTUAL_ENV"] = str(bin_dir.parent)
    return env


@pytest.fixture(scope="module")
def outside(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("outside")
    assert REPO not in d.resolve().parents
    return d


def _run(venv: Path, cwd: Path, *argv, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(a) for a in argv], cwd=cwd, env=_clean_env(venv), capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def installed(venv, outside) -> dict:
    """What the installed package says about itself, asked from outside the checkout."""
    probe = """
import json, importlib.metadata as md, retherm, retherm._core as core
from retherm import configs, locations, processes
print(json.dumps({
    "file": retherm.__file__, "version": retherm.__version__, "core_version": core.__version__,
    "dist_version": md.version("retherm"), "checkout": str(locations.checkout()),
    "output_root": str(locations.output_root()), "configs": str(configs.config_dir()), "config_names": configs.names(),
    "engine": str(processes.executable("retherm-engine")), "plant": str(processes.executable("retherm-plant")),
}))
"""
    r = _run(venv, outside, venv / "python", "-c", probe)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_the_installed_package_stands_alone(installed, venv, outside):
    pkg = Path(installed["file"]).parent
    assert venv.parent in pkg.parents, f"retherm imported from {pkg}, not from the fresh venv"
    assert installed["checkout"] == "None" and Path(installed["output_root"]) == outside
    assert installed["version"] == installed["core_version"] == installed["dist_version"] == _version()
    assert Path(installed["engine"]) == pkg / "bin" / "retherm-engine"
    assert Path(installed["plant"]) == pkg / "bin" / "retherm-plant"
    assert Path(installed["configs"]) == pkg / "configs"
    assert sorted(p.name for p in (REPO / "config").glob("*.toml")) == installed["config_names"]
    assert (pkg / "py.typed").is_file() and "class EngineConfig" in (pkg / "_core.pyi").read_text()
    for asset in ("index.html", "console.js", "console.css"):  # the console's page, package data
        assert (pkg / "console" / "static" / asset).is_file(), asset
    for name in installed["config_names"]:  # the installed engine accepts every shipped config
        r = _run(venv, outside, "retherm-engine", "--config", pkg / "configs" / name, "--check")
        assert r.returncode == 0, f"{name}: {r.stdout}{r.stderr}"


@pytest.mark.parametrize("script", SCRIPTS)
def test_console_script_help(venv, outside, script):
    r = _run(venv, outside, script, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage" in r.stdout.lower() or "options" in r.stdout.lower()


def _children_exe(pid: int) -> list[str]:
    """The executables of a process's children (Linux /proc)."""
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += (task / "children").read_text().split()
    return [os.path.realpath(f"/proc/{k}/exe") for k in kids]


class _Lines:
    """A child's output, read by a thread (so that waiting for a line has a timeout)."""

    def __init__(self, popen: subprocess.Popen):
        self.lines: list[str] = []
        self.thread = threading.Thread(target=lambda: self.lines.extend(popen.stdout), daemon=True)
        self.thread.start()

    def wait_for(self, prefix: str, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(x.startswith(prefix) for x in list(self.lines)):
                return True
            if not self.thread.is_alive():
                break
            time.sleep(0.05)
        return any(x.startswith(prefix) for x in list(self.lines))

    def text(self) -> str:
        return "".join(self.lines)


def _shot(witness, venv: Path, outside: Path, url: str) -> subprocess.CompletedProcess:
    """retherm-shot at 40 degC through the repeat rule (witnessed.measure): it must end DONE (exit 0); a FAULT
    that a host stall causes (conftest.HOST_STALL_FAULTS) is tried again (with --reset) only after a stall the
    witness saw; any other failure fails at once."""

    def run(attempt):
        argv = ["retherm-shot", "--aim-c", "40", "--lcm-url", url, "--out", outside / "shot.csv", "--overwrite"]
        return _run(venv, outside, *argv, *(["--reset"] if attempt else []), timeout=30)

    def safety(r):
        if r.returncode != 0:
            assert any(f"FAULT ({f}" in r.stdout for f in HOST_STALL_FAULTS), r.stdout + r.stderr

    def done(r):
        assert r.returncode == 0, r.stdout + r.stderr
        return r

    return measure(witness, run, done, safety)


@pytest.mark.lcm
def test_one_shot_over_lcm_with_the_installed_engine_and_plant(venv, outside, installed, witness):
    pkg_bin = Path(installed["engine"]).parent
    cfg = write_test_config(outside / "cfg_20ms.toml", source_dir=Path(installed["configs"]))
    url = random_lcm_url()
    launch = subprocess.Popen(
        [str(venv / "retherm-launch"), "--config", str(cfg), "--lcm-url", url, "--run-s", "60"],
        cwd=outside,
        env=_clean_env(venv),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out = _Lines(launch)
    try:
        assert out.wait_for("launch: running engine, plant", 30), out.text()
        exes = _children_exe(launch.pid)
        assert str(pkg_bin / "retherm-engine") in exes and str(pkg_bin / "retherm-plant") in exes, exes
        r = _shot(witness, venv, outside, url)
        assert r.returncode == 0 and re.search(r"^shot \d+: DONE", r.stdout, re.M), r.stdout
        assert (outside / "shot.csv").read_text().startswith("t_ms,")
    finally:
        launch.send_signal(signal.SIGINT)
        launch.wait(timeout=30)
        out.thread.join(timeout=10)
        launch.stdout.close()
    assert launch.returncode == 0, out.text()
    assert "launch: stopped plant (0), engine (0)" in out.text()


def test_campaign_and_synthesis_on_the_shipped_configs(venv, outside, installed):
    out = outside / "campaign"
    r = _run(venv, outside, "retherm-campaign", "--sim", "--sites", "2", "--aims", "40", "--out", out)
    assert r.returncode == 0, r.stdout + r.stderr
    meta = json.loads((out / "campaign.json").read_text())
    shipped = Path(installed["configs"])
    assert [Path(c["path"]) for c in meta["configs"]] == [shipped / "paper_pid.toml", shipped / "model_based.toml"]
    assert meta["shots"] == 4 and meta["git"] == "" and meta["command"].startswith("retherm-campaign --sim")
    assert (out / "report.md").is_file() and (out / "report.html").is_file()
    assert "with the retherm" in (out / "report.md").read_text()
    # the synthesis: base config from the package data, the design written to the current directory
    r = _run(venv, outside, "retherm-synth", "--objective", "model_based", "--paper-ranges", timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    written = outside / "model_based.toml"
    assert f"wrote {written.name}" in r.stdout or f"wrote {written}" in r.stdout, r.stdout
    assert _run(venv, outside, "retherm-engine", "--config", written, "--check").returncode == 0
