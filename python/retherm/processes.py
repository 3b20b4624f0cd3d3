"""Start and stop the engine, the plant, lcm-logger and lcm-logplayer as child processes.

Every child gets its own process group (so a Ctrl-C at the terminal reaches
only the parent, which then stops them in order) and is told by the kernel
to terminate if its parent dies, however it dies (``PR_SET_PDEATHSIG``).
:class:`ProcessGroup` stops them all (SIGINT, then SIGTERM, then SIGKILL) when
it is closed or its ``with`` block is left, also by an exception; further
SIGINTs while it is closing do not interrupt the closing.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from retherm.locations import PACKAGE_DIR, checkout
from retherm.transport import DEFAULT_LCM_URL, check_lcm_url, with_recv_buf

#: the source checkout's root (None when retherm is installed, not imported from a
#: checkout); kept for the checkout's tests and benchmarks, the package does not use it
REPO = checkout()

#: a directory with retherm-engine and retherm-plant, e.g. an install prefix's bin/
BIN_DIR_ENV = "RETHERM_BIN_DIR"
#: a CMake build directory (its top level holds the executables); set by ctest for the tests
BUILD_DIR_ENV = "RETHERM_BUILD_DIR"
#: where the wheel installs the executables (the top-level CMakeLists.txt's install rules)
PACKAGE_BIN_DIR = PACKAGE_DIR / "bin"
EXECUTABLES = ("retherm-engine", "retherm-plant")


def build_dir() -> Path | None:
    """The CMake build directory: ``$RETHERM_BUILD_DIR``, else the checkout's
    ``build/`` (None outside a checkout)."""
    if os.environ.get(BUILD_DIR_ENV):
        return Path(os.environ[BUILD_DIR_ENV])
    root = checkout()
    return root / "build" if root is not None else None


def executable_dirs(bin_dir: Path | str | None = None) -> list[tuple[Path, str]]:
    """The directories :func:`executable` searches, in order, each with where it comes from.

    A directory given explicitly (`bin_dir`, else ``$RETHERM_BIN_DIR``, else
    ``$RETHERM_BUILD_DIR``) is the only one searched: a build someone named is
    never silently replaced by another. Without one: the executables installed
    with the package (``retherm/bin``), then the build of the checkout the
    package is imported from (``<checkout>/build``); ``PATH`` comes last.
    """
    for value, why in ((bin_dir, "bin_dir"), (os.environ.get(BIN_DIR_ENV), BIN_DIR_ENV)):
        if value:
            return [(Path(value), why)]
    if os.environ.get(BUILD_DIR_ENV):
        return [(Path(os.environ[BUILD_DIR_ENV]), BUILD_DIR_ENV)]
    out = [(PACKAGE_BIN_DIR, "installed with the package")]
    root = checkout()
    if root is not None:
        out.append((root / "build", "the checkout's build"))
    return out


def executable(name: str, bin_dir: Path | str | None = None, use_path: bool = True) -> Path:
    """The path of `name` (``retherm-engine`` or ``retherm-plant``).

    Searched in :func:`executable_dirs`; without an explicit directory,
    ``PATH`` is the last resort (`use_path`).

    Raises
    ------
    FileNotFoundError
        Not found; the message lists where it looked.
    """
    dirs = executable_dirs(bin_dir)
    for d, _why in dirs:
        path = d / name
        if path.is_file() and os.access(path, os.X_OK):
            return path
    explicit = bin_dir or os.environ.get(BIN_DIR_ENV) or os.environ.get(BUILD_DIR_ENV)
    if use_path and not explicit:
        found = shutil.which(name)
        if found:
            return Path(found)
    looked = "; ".join(f"{d} ({why})" for d, why in dirs) + ("" if explicit or not use_path else "; PATH")
    raise FileNotFoundError(
        f"{name} not found in {looked}: in a checkout run `make build`; an installed retherm has it in"
        f" {PACKAGE_BIN_DIR} (or set {BIN_DIR_ENV} to the directory that holds it)"
    )


def _lcm_tool(name: str) -> str:
    """A command-line tool of the lcm 1.5.3 wheel (next to this interpreter, else on PATH)."""
    here = Path(sys.executable).parent / name
    found = str(here) if here.exists() else shutil.which(name)
    if not found:
        raise FileNotFoundError(f"{name} not found (it ships with the lcm wheel: run `make setup`)")
    return found


# lcm-logger's SCHED_FIFO priority when allowed: below the loop's threads (engine 80/79, plant 70/69), above normal work
LOGGER_FIFO_PRIORITY = 50


def lcm_logger() -> str:
    """lcm-logger, which records every message of a URL to a file."""
    return _lcm_tool("lcm-logger")


def lcm_logplayer() -> str:
    """lcm-logplayer, which replays a log."""
    return _lcm_tool("lcm-logplayer")


@dataclass
class Child:
    name: str
    popen: subprocess.Popen
    log_path: Path | None


class ProcessGroup:
    """Children that live and die together.

    Parameters
    ----------
    log_dir : Path, optional
        Where each child's stdout/stderr go (``<name>.log``); else they are
        inherited.
    bin_dir : Path, optional
        Where retherm-engine and retherm-plant are (default: see
        :func:`executable`).
    """

    def __init__(self, log_dir: Path | None = None, bin_dir: Path | str | None = None):
        self.log_dir = Path(log_dir) if log_dir else None
        self.bin_dir = bin_dir
        if self.log_dir:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        self.children: list[Child] = []

    def start(
        self, name: str, argv: list[str], env: dict[str, str] | None = None, fifo_priority: int | None = None
    ) -> Child:
        """Start `argv` as child `name` (`env`: variables added to this process's environment; `fifo_priority`:
        SCHED_FIFO at that priority when this process may ask for it, else the normal policy)."""
        log_path = self.log_dir / f"{name}.log" if self.log_dir else None
        out = open(log_path, "a") if log_path else None  # noqa: SIM115 - closed with the child; earlier runs kept
        if out:
            out.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')}: {' '.join(map(str, argv))}\n")
            out.flush()
        popen = subprocess.Popen(
            [str(a) for a in argv],
            stdout=out,
            stderr=subprocess.STDOUT if out else None,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=_die_with_parent if fifo_priority is None else lambda: _die_with_parent(fifo_priority),
            env={**os.environ, **env} if env else None,
        )
        if out:
            out.close()
        child = Child(name, popen, log_path)
        self.children.append(child)
        return child

    def start_engine(self, config: Path | str, url: str = DEFAULT_LCM_URL, extra: list[str] | None = None) -> Child:
        check_lcm_url(url)
        argv = [executable("retherm-engine", self.bin_dir), "--config", config, "--lcm-url", url, *(extra or [])]
        return self.start("engine", argv)

    def start_plant(
        self,
        tau_ms: float,
        kappa: float,
        url: str = DEFAULT_LCM_URL,
        noise_c: float = 0.0,
        seed: int = 1,
        room_c: float = 20.0,
        extra: list[str] | None = None,
        name: str = "plant",
    ) -> Child:
        check_lcm_url(url)
        argv = [
            executable("retherm-plant", self.bin_dir),
            "--tau-ms",
            tau_ms,
            "--kappa",
            kappa,
            "--noise-c",
            noise_c,
            "--seed",
            seed,
            "--room-c",
            room_c,
            "--lcm-url",
            url,
            *(extra or []),
        ]
        return self.start(name, argv)

    def start_console(self, url: str = DEFAULT_LCM_URL, port: int = 8765, token: str | None = None) -> Child:
        """The operator console (retherm.console) on `url`, listening on 127.0.0.1:`port`, with
        `token` as its access token (else it makes one and prints it)."""
        check_lcm_url(url)
        argv = [sys.executable, "-m", "retherm.console.cli", "--lcm-url", url, "--port", port]
        from retherm.console.cli import TOKEN_ENV  # light: the console's server is imported by the child only

        return self.start("console", argv, env={TOKEN_ENV: token} if token else None)

    def start_logger(self, path: Path, url: str = DEFAULT_LCM_URL) -> Child:
        check_lcm_url(url)
        if Path(path).exists():
            raise FileExistsError(f"{path} exists: not overwriting a recording")
        # A larger socket receive buffer than the kernel's default 208 KiB (transport.RECV_BUF_BYTES): on a
        # loaded host (a sanitizer build) a burst of the probe's 3 kHz samples overflowed it and a shot's result
        # was lost from the recording.
        url = with_recv_buf(url)
        # Real-time below the loop (the engine's 80/79, the plant's 70/69) and above everything else: at normal
        # priority a loaded host starved it until the socket overflowed, and a shot's result (a large message
        # of many datagrams) was missing from the campaign's recording (make stress, run 12).
        return self.start(
            "lcm-logger", [lcm_logger(), f"--lcm-url={url}", "--quiet", str(path)], fifo_priority=LOGGER_FIFO_PRIORITY
        )

    def start_logplayer(
        self, path: Path, url: str = DEFAULT_LCM_URL, speed: float = 1.0, channels: str | None = None
    ) -> Child:
        """Replay a recorded log on `url` (`channels`: a regular expression of
        the channels to play; all by default)."""
        check_lcm_url(url)
        if not Path(path).is_file():
            raise FileNotFoundError(f"{path}: no such log file to replay")
        argv = [lcm_logplayer(), f"--lcm-url={url}", f"--speed={speed:g}"]
        if channels:
            argv.append(f"--regexp={channels}")
        return self.start("lcm-logplayer", [*argv, str(path)])

    def dead(self) -> list[Child]:
        """Children that have exited."""
        return [c for c in self.children if c.popen.poll() is not None]

    def stop(self, child: Child, timeout_s: float = 3.0) -> int:
        """Stop one child: SIGINT, then SIGTERM, then SIGKILL to its group."""
        p = child.popen
        for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, timeout_s), (signal.SIGKILL, timeout_s)):
            if p.poll() is not None:
                break
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                break
            try:
                p.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        rc = p.wait()
        if child in self.children:
            self.children.remove(child)
        return rc

    def close(self) -> dict[str, int]:
        """Stop every child (last started first); their exit codes by name.

        SIGINT is ignored while closing, so that a second Ctrl-C cannot leave
        a child running half-stopped.
        """
        codes = {}
        in_main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main else None
        try:
            for child in reversed(list(self.children)):
                codes[child.name] = self.stop(child)
        finally:
            if in_main:
                signal.signal(signal.SIGINT, previous)
        return codes

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _die_with_parent(fifo_priority: int | None = None) -> None:
    """In the child before exec: SIGTERM when the parent dies (Linux prctl); SCHED_FIFO at `fifo_priority` if
    given and allowed (as root), else the normal policy."""
    libc = ctypes.CDLL(None, use_errno=True)
    pr_set_pdeathsig = 1
    libc.prctl(pr_set_pdeathsig, signal.SIGTERM)
    if fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
        except OSError:  # not allowed: the normal policy
            pass


def wait_until(predicate, timeout_s: float, interval_s: float = 0.02) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(interval_s)
    return predicate()
