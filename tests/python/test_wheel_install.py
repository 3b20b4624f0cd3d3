"""The wheel needs no checkout (issue 11), and it is portable: built from this
checkout, repaired by auditwheel to a manylinux tag, installed in a fresh virtual
environment, and run from a directory outside the checkout with nothing of the
checkout on the path: one shot over LCM through retherm-launch (the engine and
plant installed in the package) and retherm-shot, a simulated campaign and a
synthesis on the shipped configs (package data), every console script's --help;
every library its ELF files load is the manylinux policy's (or a dependency of
one), none from the build tree or a Debian -dev package (toml++ is compiled in,
liblcm linked statically). Then the README's own command, ``pip install .``, in
another fresh venv with pip's default build isolation, from PyPI.

One build serves both, in the CMake build directory of the checkout that
pyproject.toml names, ``build/<wheel tag>``, reused (the core is not compiled
again), behind a lock: the README's ``pip install .`` in a fresh venv, with
pip's default build isolation (its build requirements and the run-time
dependencies from PyPI), keeping its temporary files (``PIP_NO_CLEAN``, under a
directory of the test's own) so that the wheel it built can be repaired as
``make wheel`` repairs (tools/build_wheel.sh --wheel). The isolated build
environment lies at a new temporary path each time, so the compile commands of
the pybind11 module and the apps change and ninja compiles those again: 2-4 min
on this VM, 6 min in a fresh clone (``make wheel``'s offline build, which would
compile them back, is not run here; it would double that). The repaired wheel goes into a second fresh venv,
which gets the wheel's dependencies from the project's venv through a .pth line
(``--system-site-packages`` would give the system's site-packages, not the
venv's): pip installs it with ``--no-index``, the dependencies it declares must be
satisfied there, nothing is downloaded. Not named *_lcm: the sanitizer builds do
not rerun it.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import shutil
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
# `pip install .` on this 2-core VM, busy with other work (load 1.5-4): 105-239 s with build/<wheel tag> reused
# (the pybind11 module and the apps compiled again for the new isolated environment), 348 s cold (a fresh
# clone: the core too); of that, the isolated environment and the run-time dependencies about 1 min
PIP_INSTALL_TIMEOUT_S = 900  # 348-436 s cold on a busy 2-core VM (README, Installing)
REPAIR_TIMEOUT_S = 120
BUILD_LOCK = REPO / "build" / "wheel-build.lock"  # one build at a time in build/<wheel tag> (tools/build_wheel.sh)


def _version() -> str:
    text = (REPO / "python" / "retherm" / "_version.py").read_text()
    return re.search(r'^__version__ = "([^"]+)"', text, re.M).group(1)


@pytest.fixture(scope="module")
def pip_install_dot(tmp_path_factory):
    """README, Installing: `pip install .` in the checkout, run in a fresh venv as after `source
    <venv>/bin/activate`, with pip's default build isolation. Yields that venv's root, pip's output and the
    wheel pip built (kept: PIP_NO_CLEAN, pip's temporary files under a directory of this fixture)."""
    root = tmp_path_factory.mktemp("venv-pip-install-dot")
    keep = tmp_path_factory.mktemp("pip-tmp")
    try:
        subprocess.run([sys.executable, "-m", "venv", str(root)], check=True, timeout=120)
        env = _clean_env(root / "bin")
        assert shutil.which("pip", path=env["PATH"]) == str(root / "bin" / "pip")
        # 2 cores shared with the other tests (ctest -j 2): two compile jobs at the lowest priority, so that the
        # LCM tests running beside a cold build (their clients, lcm-logger) are not starved
        env.update(CMAKE_BUILD_PARALLEL_LEVEL="2", PIP_NO_CLEAN="1", TMPDIR=str(keep))
        (REPO / "build").mkdir(exist_ok=True)
        with open(BUILD_LOCK, "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            t0 = time.monotonic()
            r = subprocess.run(
                ["pip", "install", "."],
                cwd=REPO,
                env=env,
                capture_output=True,
                text=True,
                timeout=PIP_INSTALL_TIMEOUT_S,
                preexec_fn=lambda: os.nice(19),
            )
            took = time.monotonic() - t0
        assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
        built = list(keep.glob("pip-ephem-wheel-cache-*/wheels/**/retherm-*.whl"))
        assert len(built) == 1, (built, r.stdout[-2000:])
        raw = tmp_path_factory.mktemp("dist-raw") / built[0].name
        shutil.copy(built[0], raw)
        shutil.rmtree(keep, ignore_errors=True)  # the isolated build environment: some 300 MB
        print(f"pip install . took {took:.1f} s; it built {raw.name}, {raw.stat().st_size} bytes")
        yield {"root": root, "stdout": r.stdout, "wheel": raw}
    finally:
        shutil.rmtree(keep, ignore_errors=True)
        shutil.rmtree(root, ignore_errors=True)  # scipy, matplotlib ...: some 400 MB


@pytest.fixture(scope="module")
def wheel(pip_install_dot, tmp_path_factory) -> Path:
    """The wheel `pip install .` built, repaired as `make wheel` repairs (tools/build_wheel.sh --wheel)."""
    dist = tmp_path_factory.mktemp("dist")
    r = subprocess.run(
        ["bash", str(REPO / "tools" / "build_wheel.sh"), "--wheel", str(pip_install_dot["wheel"]), "--out", str(dist)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHON": sys.executable},  # the project's interpreter, with auditwheel and patchelf
        timeout=REPAIR_TIMEOUT_S,
    )
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    wheels = list(dist.glob("retherm-*.whl"))
    assert len(wheels) == 1, wheels
    assert r.stdout.splitlines()[-1] == str(wheels[0]), r.stdout[-2000:]
    sizes = re.findall(r"^build_wheel: (?:repairing|repaired) \S+, (\d+) bytes$", r.stdout, re.M)
    print(f"repaired: {wheels[0].name}, bytes before/after: {sizes}")
    return wheels[0]


@pytest.fixture(scope="module")
def wheel_tag(wheel) -> str:
    """The platform tag auditwheel finds the repaired wheel consistent with."""
    r = subprocess.run(
        [sys.executable, "-m", "auditwheel", "show", str(wheel)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r'consistent\s+with\s+the\s+following\s+platform\s+tag:\s+"([^"]+)"', r.stdout)
    assert m, r.stdout
    return m.group(1)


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
    t0 = time.monotonic()
    r = subprocess.run(
        [str(py), "-m", "pip", "install", "--no-index", "--disable-pip-version-check", str(wheel)],
        capture_output=True,
        text=True,
        env=_clean_env(root / "bin"),
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    print(f"{wheel.name} installed in {time.monotonic() - t0:.1f} s")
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
    "file": retherm.__file__, "core_file": core.__file__, "version": retherm.__version__,
    "core_version": core.__version__,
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


LOADER = {"linux-vdso.so.1", "ld-linux-x86-64.so.2"}  # the kernel's vDSO and glibc's loader


def _ldd(elf: Path) -> dict[str, str]:
    """What the dynamic loader resolves for an ELF file, name -> path (`ldd`, without LD_LIBRARY_PATH);
    a library it does not find fails."""
    r = subprocess.run(["ldd", str(elf)], capture_output=True, text=True, env={"PATH": os.defpath}, timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr
    libs = {}
    for line in r.stdout.splitlines():
        line = line.strip()
        assert "not found" not in line, f"{elf}: {line}"
        m = re.match(r"(\S+) => (\S+) \(0x[0-9a-f]+\)$", line) or re.match(r"((\S+)) \(0x[0-9a-f]+\)$", line)
        assert m, f"{elf}: unexpected ldd line {line!r}"
        libs[Path(m.group(1)).name] = m.group(2)
    return libs


def _dynamic(elf: Path) -> tuple[list[str], list[str]]:
    """An ELF file's NEEDED libraries and its RPATH/RUNPATH entries (`readelf -d`)."""
    r = subprocess.run(["readelf", "-d", str(elf)], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    needed = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", r.stdout)
    paths = re.findall(r"\((?:RPATH|RUNPATH)\)\s+Library (?:rpath|runpath): \[([^\]]*)\]", r.stdout)
    return needed, [p for entry in paths for p in entry.split(":") if p]


def _policy_libs(tag: str) -> set[str]:
    """The libraries a manylinux policy lets a wheel take from the system (auditwheel's own policy file)."""
    import auditwheel

    policies = json.loads((Path(auditwheel.__file__).parent / "policy" / "manylinux-policy.json").read_text())
    found = [p for p in policies if tag in {f"{n}_x86_64" for n in [p["name"], *p["aliases"]]}]
    assert len(found) == 1, tag
    return set(found[0]["lib_whitelist"])


def test_the_repaired_wheel_is_manylinux_and_loads_nothing_from_the_build(wheel, wheel_tag, installed, venv):
    """auditwheel show names a manylinux tag (the wheel's own), and every library that the installed
    module and executables load is the policy's (glibc, libstdc++, libgcc_s, GLib ...: the system's, with
    what those load themselves, GLib's libpcre2-8), or lies inside the installed wheel (retherm.libs, where
    auditwheel grafts any other). Nothing from the build tree, no toml++ (compiled in), no liblcm at all: the
    apps contain the lcm wheel's static liblcm 1.5.3, so Debian's liblcm 1.3.1 can never be loaded."""
    assert re.fullmatch(r"manylinux_2_\d+_x86_64", wheel_tag), wheel_tag
    assert wheel_tag in wheel.name, (wheel_tag, wheel.name)
    policy = _policy_libs(wheel_tag)
    pkg = Path(installed["file"]).parent
    elfs = [Path(installed["core_file"]), pkg / "bin" / "retherm-engine", pkg / "bin" / "retherm-plant"]
    assert [e.parent for e in elfs] == [pkg, pkg / "bin", pkg / "bin"] and all(e.is_file() for e in elfs), elfs
    for elf in elfs:
        needed, runpath = _dynamic(elf)
        assert not [n for n in needed if "lcm" in n or "toml" in n], f"{elf.name} needs {needed}"
        # an RPATH that auditwheel writes is relative ($ORIGIN/...): none into the build tree or a site-packages
        assert all(p.startswith("$ORIGIN") for p in runpath), f"{elf.name}: RPATH/RUNPATH {runpath}"
        libs = _ldd(elf)
        from_policy = set(policy) | LOADER
        for name, path in libs.items():
            if name in policy:
                from_policy |= set(_ldd(Path(path)))
        for name, path in libs.items():
            real = Path(path).resolve() if path.startswith("/") else None
            assert "toml" not in name and "lcm" not in name, f"{elf.name} loads {name} from {path}"
            assert real is None or REPO not in real.parents, f"{elf.name} loads {name} from the checkout: {path}"
            inside = real is not None and venv.parent in real.parents
            assert name in from_policy or inside, (
                f"{elf.name} loads {name} from {path}: neither of the {wheel_tag} policy nor in the installed wheel"
            )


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
        # --allow-unfit-host: launch's host check finds a VM without PREEMPT_RT unfit to treat
        [str(venv / "retherm-launch"), "--config", str(cfg), "--lcm-url", url, "--run-s", "60", "--allow-unfit-host"],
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


def test_pip_install_dot_as_the_readme_says(pip_install_dot, outside):
    """`pip install .` (the fixture) built in pip's isolated environment and installed a retherm that stands
    alone: imported from that venv with its own lcm and numpy (from PyPI), its engine accepting the shipped
    config, and its ELF files loading nothing from the checkout and no libtomlplusplus."""
    root, out = pip_install_dot["root"], pip_install_dot["stdout"]
    assert "Installing build dependencies" in out, out[-4000:]  # pip's isolated build environment
    assert re.search(rf"^Successfully installed .*\bretherm-{re.escape(_version())}\b", out, re.M), out[-4000:]
    here = outside / "pip-install-dot"
    here.mkdir()
    probe = (
        "import json, lcm, numpy, retherm, retherm._core as core; print(json.dumps({'file': retherm.__file__,"
        " 'core_file': core.__file__, 'lcm': lcm.__file__, 'numpy': numpy.__file__, 'version': core.__version__}))"
    )
    p = _run(root / "bin", here, root / "bin" / "python", "-c", probe)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    for key in ("file", "core_file", "lcm", "numpy"):
        assert root in Path(got[key]).parents, f"{key} imported from {got[key]}, not from the fresh venv"
    assert got["version"] == _version()
    pkg = Path(got["file"]).parent
    c = _run(root / "bin", here, "retherm-engine", "--config", pkg / "configs" / "paper_pid.toml", "--check")
    assert c.returncode == 0, c.stdout + c.stderr
    for elf in (Path(got["core_file"]), pkg / "bin" / "retherm-engine", pkg / "bin" / "retherm-plant"):
        for name, path in _ldd(elf).items():
            assert "toml" not in name and "lcm" not in name, f"{elf.name} loads {name} from {path}"
            assert name in LOADER or REPO not in Path(path).resolve().parents, f"{elf.name}: {name} from {path}"
