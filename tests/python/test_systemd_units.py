"""The systemd units of deploy/ (docs/deployment.md), checked without installing them.

Nothing is written outside pytest's tmp directories and no unit is started: this container's PID 1 is not
systemd, and the units are for a lab machine.

- ``systemd-analyze verify --man=no`` on every unit of deploy/systemd, in a tmp copy. verify checks that
  each Exec*= executable exists, and the units name the installed ones (/opt/retherm/venv/bin/...): the copy
  therefore points them at this checkout's real executables instead (``$RETHERM_BUILD_DIR``'s
  retherm-engine and retherm-plant, the lcm wheel's lcm-logger of this interpreter, and for
  retherm-console, a console script the checkout's .venv does not install, a tmp stand-in that runs
  ``python -m retherm.console.cli``), and its EnvironmentFile= at a tmp copy of deploy/retherm.env. Any
  line verify prints about a retherm unit is a failure (an unknown directive is only a warning to it, with
  exit status 0).
- The properties that matter for safety: the engine and the bridge are never restarted by systemd
  (Restart=no, nothing that starts them on a failure, retherm.target cannot be enabled), the real-time
  limits the engine and the plant need (LimitRTPRIO at least the priority they ask for, LimitMEMLOCK=infinity
  for the engine's mlockall, RestrictRealtime not set), no service runs as root, the console on loopback, the
  isolated cores of the engine and the plant not shared.
- Each Exec*= command line of a retherm program, expanded as systemd does (``%%``, ``${VAR}``, ``$VAR``
  from deploy/retherm.env), is accepted by the real program: every option appears in its ``--help``; the
  engine's whole command line passes ``--check`` (with the checkout's config/paper_pid.toml for
  /etc/retherm/controller.toml); the console's passes its own argument checks.
- Each check fails on a deliberately broken copy (a misspelt directive, a missing executable, a restart
  policy, a priority above the limit, an unknown option ...).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest
import retherm._core as core

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"
UNIT_DIR = DEPLOY / "systemd"
ENV_FILE = DEPLOY / "retherm.env"
DOC = REPO / "docs" / "deployment.md"

INSTALLED_BIN = "/opt/retherm/venv/bin/"
INSTALLED_ENV = "/etc/retherm/retherm.env"
INSTALLED_CONFIG = "/etc/retherm/controller.toml"

ENGINE, PLANT, CONSOLE, LOGGER = (
    "retherm-engine.service",
    "retherm-plant.service",
    "retherm-console.service",
    "retherm-logger.service",
)
#: the units that run for the whole session, as the unprivileged user
LONG_RUNNING = (ENGINE, PLANT, CONSOLE, LOGGER)
#: the units on the laser's path, which systemd must never restart
TREATMENT = (ENGINE, PLANT)
ALL_UNITS = (
    ENGINE,
    PLANT,
    CONSOLE,
    LOGGER,
    "retherm-multicast-route.service",
    "retherm-cpufreq.service",
    "retherm.target",
)
ENGINE_DEFAULT_PRIORITY = 80  # retherm-engine --priority's default (cpp/apps/engine_main.cc)
PLANT_PRIORITY = 70  # retherm-plant's pulse thread (cpp/apps/plant_main.cc; its receive thread 69)


# --- reading units as systemd does (the subset the units use) ---------------------------------------------


def parse_unit(text: str) -> dict[str, list[tuple[str, str]]]:
    """Sections -> (key, value) in order; comments (# ;) and blank lines dropped, `\\` continues a line."""
    sections: dict[str, list[tuple[str, str]]] = {}
    current = None
    pending = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not pending and (not line or line[0] in "#;"):
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line, pending = pending + line, ""
        if line.startswith("[") and line.endswith("]"):
            current = line[1:-1]
            sections.setdefault(current, [])
            continue
        key, sep, value = line.partition("=")
        if current is None or not sep:
            raise ValueError(f"not a unit file line: {raw!r}")
        sections[current].append((key.strip(), value.strip()))
    return sections


def values(unit: dict, section: str, key: str) -> list[str]:
    """The values of a list setting (an empty assignment resets the list, as in systemd)."""
    out: list[str] = []
    for k, v in unit.get(section, []):
        if k == key:
            out = [] if v == "" else [*out, v]
    return out


def value(unit: dict, section: str, key: str) -> str | None:
    """The effective value of a single-valued setting (the last assignment), None if absent."""
    found = [v for k, v in unit.get(section, []) if k == key]
    return found[-1] if found else None


def parse_env(text: str) -> dict[str, str]:
    """An EnvironmentFile= (KEY=VALUE lines, # comments, optional quotes)."""
    env = {}
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        key, sep, val = line.partition("=")
        assert sep, f"not an environment line: {raw!r}"
        val = val.strip()
        if len(val) >= 2 and val[0] == val[-1] and val[0] in "'\"":
            val = val[1:-1]
        env[key.strip()] = val
    return env


def exec_argv(command: str, env: dict[str, str]) -> list[str]:
    """An Exec*= command line as systemd runs it: the prefixes (- @ + ! :) dropped, words split with quotes,
    specifiers resolved (only %% is used), then ``${VAR}`` replaced inside a word and a word ``$VAR`` split
    into the words of its value (``$$`` is a literal $)."""
    command = command.lstrip("-@+!:")
    out: list[str] = []
    for word in shlex.split(command):
        if re.search(r"%[^%]", word.replace("%%", "")):
            raise ValueError(f"a specifier other than %% in {word!r}: resolve it here first")
        word = word.replace("%%", "%")
        whole = re.fullmatch(r"\$([A-Za-z_][A-Za-z0-9_]*)", word)
        if whole:
            out.extend(env.get(whole.group(1), "").split())
            continue
        out.append(
            re.sub(
                r"\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)\}", lambda m: "$" if m.group(0) == "$$" else env[m.group(1)], word
            )
        )
    return out


def exec_lines(unit: dict) -> list[str]:
    return [
        v for key in ("ExecStartPre", "ExecStart", "ExecStartPost", "ExecStop") for v in values(unit, "Service", key)
    ]


def program(argv: list[str]) -> str:
    return Path(argv[0]).name


def options_of(argv: list[str]) -> list[str]:
    """The option names of a command line (``--x=1`` -> ``--x``)."""
    return [w.split("=", 1)[0] for w in argv[1:] if w.startswith("-") and w != "-"]


def load_texts() -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(UNIT_DIR.iterdir()) if p.is_file()}


def priority_of(argv: list[str], default: int) -> int:
    for i, w in enumerate(argv):
        if w == "--priority":
            return int(argv[i + 1])
        if w.startswith("--priority="):
            return int(w.split("=", 1)[1])
    return default


def cpus(spec: str | None) -> set[int]:
    out: set[int] = set()
    for part in (spec or "").replace(",", " ").split():
        lo, _, hi = part.partition("-")
        out.update(range(int(lo), int(hi or lo) + 1))
    return out


# --- the checks: each returns its problems, so that a broken copy can be shown to fail ---------------------


def safety_problems(texts: dict[str, str], env_text: str) -> list[str]:
    """What the units must keep for the laser's safety and for real time (docs/deployment.md)."""
    from retherm.console.cli import is_loopback
    from retherm.transport import check_lcm_url

    problems: list[str] = []
    units = {name: parse_unit(text) for name, text in texts.items()}
    env = parse_env(env_text)
    for name in ALL_UNITS:
        if name not in units:
            problems.append(f"{name} is missing from deploy/systemd")
    if problems:
        return problems
    try:
        check_lcm_url(env["RETHERM_LCM_URL"])
    except (KeyError, ValueError) as e:
        problems.append(f"retherm.env: RETHERM_LCM_URL is not an accepted URL: {e}")

    # never restarted into treatment
    for name in TREATMENT:
        u = units[name]
        if value(u, "Service", "Restart") != "no":
            problems.append(f"{name}: Restart={value(u, 'Service', 'Restart')}, must be Restart=no, set explicitly")
        if value(u, "Service", "RestartForceExitStatus"):
            problems.append(f"{name}: RestartForceExitStatus= restarts it")
        if "Install" in u:
            problems.append(f"{name}: has an [Install] section (it must not be enabled at boot)")
    if "Install" in units["retherm.target"]:
        problems.append("retherm.target: has an [Install] section (it must not be enabled at boot)")
    for name, u in units.items():
        for key in ("OnFailure", "OnSuccess", "Upholds"):
            for v in values(u, "Unit", key):
                hit = set(v.split()) & set(TREATMENT)
                if hit:
                    problems.append(f"{name}: {key}= starts {sorted(hit)}")
        if not name.endswith((".service", ".target")):
            problems.append(f"{name}: a {Path(name).suffix} unit could start a service by itself")
    # every retherm unit a unit names exists (systemd-analyze verify does not say so)
    for name, u in units.items():
        for key in ("Requires", "Wants", "BindsTo", "PartOf", "After", "Before", "Conflicts"):
            for dep in " ".join(values(u, "Unit", key)).split():
                if dep.startswith("retherm") and dep not in units:
                    problems.append(f"{name}: {key}={dep}, which is not in deploy/systemd")
    wants = set(" ".join(values(units["retherm.target"], "Unit", "Wants")).split())
    for name in ALL_UNITS[:-1]:
        if name not in wants:
            problems.append(f"retherm.target does not want {name}")

    # the unprivileged user, the environment file, the installed executables, hardening
    for name in LONG_RUNNING:
        u = units[name]
        user = value(u, "Service", "User")
        if not user or user in ("root", "0"):
            problems.append(f"{name}: User={user} (must be an unprivileged user)")
        if INSTALLED_ENV not in values(u, "Service", "EnvironmentFile"):
            problems.append(f"{name}: does not read EnvironmentFile={INSTALLED_ENV}")
        for key, want in (("NoNewPrivileges", "yes"), ("ProtectSystem", "strict"), ("PrivateTmp", "yes")):
            if value(u, "Service", key) != want:
                problems.append(f"{name}: {key}={value(u, 'Service', key)}, want {want}")
        for line in values(u, "Service", "ExecStart"):
            if not line.lstrip("-@+!:").startswith(INSTALLED_BIN):
                problems.append(f"{name}: ExecStart not under {INSTALLED_BIN}: {line}")
        if "retherm.target" not in " ".join(values(u, "Unit", "PartOf")).split():
            problems.append(f"{name}: not PartOf=retherm.target")

    # real time: the limits that the programs' own scheduling needs
    def rtprio(name: str) -> int:
        v = value(units[name], "Service", "LimitRTPRIO")
        return int(v) if v and v.isdigit() else -1

    for line in values(units[ENGINE], "Service", "ExecStart"):
        argv = exec_argv(line, env)
        prio = priority_of(argv, ENGINE_DEFAULT_PRIORITY)
        if "--no-realtime" in argv:
            problems.append(f"{ENGINE}: ExecStart has --no-realtime")
        if rtprio(ENGINE) < max(prio, ENGINE_DEFAULT_PRIORITY):
            problems.append(f"{ENGINE}: LimitRTPRIO={rtprio(ENGINE)} is below the control thread's priority {prio}")
    if value(units[ENGINE], "Service", "LimitMEMLOCK") != "infinity":
        problems.append(f"{ENGINE}: LimitMEMLOCK={value(units[ENGINE], 'Service', 'LimitMEMLOCK')}, want infinity")
    if value(units[ENGINE], "Service", "CPUSchedulingPolicy"):
        problems.append(f"{ENGINE}: CPUSchedulingPolicy= set (the engine sets its own threads' policies)")
    if rtprio(PLANT) < PLANT_PRIORITY:
        problems.append(f"{PLANT}: LimitRTPRIO={rtprio(PLANT)} is below the pulse thread's {PLANT_PRIORITY}")
    for name in (ENGINE, PLANT, LOGGER):
        if value(units[name], "Service", "RestrictRealtime") == "yes":
            problems.append(f"{name}: RestrictRealtime=yes forbids SCHED_FIFO")
    if value(units[LOGGER], "Service", "CPUSchedulingPolicy") == "fifo":
        p = int(value(units[LOGGER], "Service", "CPUSchedulingPriority") or 0)
        if p >= PLANT_PRIORITY - 1:
            problems.append(f"{LOGGER}: SCHED_FIFO {p} is not below the plant's threads ({PLANT_PRIORITY - 1})")

    # the isolated cores: the engine's and the plant's own, shared with nothing else
    affinity = {name: cpus(value(units[name], "Service", "CPUAffinity")) for name in LONG_RUNNING}
    for name in TREATMENT:
        if not affinity[name]:
            problems.append(f"{name}: no CPUAffinity=")
        for other in LONG_RUNNING:
            if other != name and affinity[name] & affinity[other]:
                problems.append(f"{name} shares CPUs {sorted(affinity[name] & affinity[other])} with {other}")

    # the console on loopback only
    for line in values(units[CONSOLE], "Service", "ExecStart"):
        argv = exec_argv(line, env)
        if "--allow-remote" in argv:
            problems.append(f"{CONSOLE}: --allow-remote")
        host = argv[argv.index("--host") + 1] if "--host" in argv else "127.0.0.1"
        if not is_loopback(host):
            problems.append(f"{CONSOLE}: --host {host} is not loopback")
    return problems


def verify_problems(texts: dict[str, str], env_text: str, tmp: Path) -> list[str]:
    """systemd-analyze verify on a copy of the units whose executables are this checkout's (module docstring)."""
    from retherm.processes import executable, lcm_logger

    stand_in = tmp / "bin" / "retherm-console"
    stand_in.parent.mkdir(parents=True, exist_ok=True)
    stand_in.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m retherm.console.cli "$@"\n')
    stand_in.chmod(0o755)
    real = {
        "retherm-engine": str(executable("retherm-engine")),
        "retherm-plant": str(executable("retherm-plant")),
        "retherm-console": str(stand_in),
        "lcm-logger": lcm_logger(),
    }
    (tmp / "retherm.env").write_text(env_text)
    units = tmp / "units"
    units.mkdir(exist_ok=True)
    for name, text in texts.items():
        for prog, path in real.items():
            text = re.sub(re.escape(INSTALLED_BIN + prog) + r"(?=\s|$)", path, text)
        text = text.replace(INSTALLED_ENV, str(tmp / "retherm.env"))
        (units / name).write_text(text)
    leftover = [n for n in texts if INSTALLED_BIN in (units / n).read_text()]
    problems = [f"{n}: an executable under {INSTALLED_BIN} this test does not know" for n in leftover]
    cmd = [SYSTEMD_ANALYZE, "verify", "--man=no", "--recursive-errors=no", *sorted(str(p) for p in units.iterdir())]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env={**os.environ, "SYSTEMD_COLORS": "0"})
    problems += [line for line in (r.stdout + r.stderr).splitlines() if "retherm" in line]
    if r.returncode != 0:
        problems.append(f"systemd-analyze verify exited {r.returncode}: {r.stdout}{r.stderr}")
    return problems


@cache
def help_text(prog: str) -> str:
    from retherm.processes import executable, lcm_logger

    cmd = {
        "retherm-engine": [str(executable("retherm-engine")), "--help"],
        "retherm-plant": [str(executable("retherm-plant")), "--help"],
        "retherm-console": [sys.executable, "-m", "retherm.console.cli", "--help"],
        "lcm-logger": [lcm_logger(), "--help"],  # exits 1, help on stderr
    }[prog]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=30, cwd=REPO)
    text = r.stdout + r.stderr
    assert "--help" in text, f"{cmd} printed no help: {text}"
    return text


def option_problems(texts: dict[str, str], env_text: str) -> list[str]:
    """Each retherm program's Exec*= command line is one the real program accepts."""
    from retherm.console import cli as console_cli
    from retherm.processes import executable

    problems: list[str] = []
    env = parse_env(env_text)
    for name, text in texts.items():
        unit = parse_unit(text)
        for line in exec_lines(unit):
            argv = exec_argv(line, env)
            prog = program(argv)
            if not argv[0].startswith(INSTALLED_BIN):
                continue  # /sbin/ip, /bin/sh: the system's
            if prog not in ("retherm-engine", "retherm-plant", "retherm-console", "lcm-logger"):
                problems.append(f"{name}: {prog} is not a program this test knows")
                continue
            helped = help_text(prog)
            for opt in options_of(argv):
                if not re.search(r"(?<![\w-])" + re.escape(opt) + r"(?![\w-])", helped):
                    problems.append(f"{name}: {prog} has no option {opt} (not in its --help)")
            if prog == "retherm-engine":
                # the whole command line, with the checkout's config for /etc/retherm/controller.toml
                args = [str(REPO / "config" / "paper_pid.toml") if a == INSTALLED_CONFIG else a for a in argv[1:]]
                if "--check" not in args:
                    args.append("--check")
                r = subprocess.run(
                    [str(executable("retherm-engine")), *args], capture_output=True, text=True, timeout=30
                )
                if r.returncode != 0:
                    problems.append(f"{name}: retherm-engine {' '.join(args)} exited {r.returncode}: {r.stderr}")
            if prog == "retherm-console":
                ap = console_cli.parser()
                try:
                    console_cli.check_args(ap, ap.parse_args(argv[1:]))
                except SystemExit as e:
                    problems.append(f"{name}: retherm-console refuses {argv[1:]} (exit {e.code})")
    return problems


# --- the tests -----------------------------------------------------------------------------------------------

SYSTEMD_ANALYZE = shutil.which("systemd-analyze") or "/usr/bin/systemd-analyze"


@pytest.fixture()
def analyze():
    if not Path(SYSTEMD_ANALYZE).exists():
        pytest.skip("systemd-analyze not installed (Debian's systemd package)")
    return SYSTEMD_ANALYZE


def test_units_pass_systemd_analyze_verify(analyze, build_dir, tmp_path):
    texts = load_texts()
    assert set(ALL_UNITS) <= set(texts), sorted(texts)
    assert verify_problems(texts, ENV_FILE.read_text(), tmp_path) == []


def test_units_keep_the_safety_and_realtime_properties():
    assert safety_problems(load_texts(), ENV_FILE.read_text()) == []


def test_exec_command_lines_are_accepted_by_the_real_programs(build_dir, capsys):
    assert option_problems(load_texts(), ENV_FILE.read_text()) == []


def test_exec_expansion_is_systemds():
    env = {"A": "x y", "U": "udpm://239.255.76.67:7667?ttl=0"}
    assert exec_argv("-/p --u=${U}&b=1 $A 'q $$g' %%Y", env) == [
        "/p",
        "--u=udpm://239.255.76.67:7667?ttl=0&b=1",
        "x",
        "y",
        "q $g",
        "%Y",
    ]
    logger = parse_unit(load_texts()[LOGGER])
    argv = exec_argv(values(logger, "Service", "ExecStart")[0], parse_env(ENV_FILE.read_text()))
    assert argv[-1] == "/var/log/retherm/retherm-%Y%m%d-%H%M%S.lcmlog"
    assert argv[1] == "--lcm-url=udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304"


#: (unit, text to replace, its replacement, the check that must catch it)
BROKEN = [
    (ENGINE, "LimitRTPRIO=80", "LimitRTPRO=80", "verify"),
    (ENGINE, "LimitRTPRIO=80", "LimitRTPRO=80", "safety"),
    (CONSOLE, "ProtectSystem=strict", "ProtectSytem=strict", "verify"),
    (
        ENGINE,
        "ExecStart=/opt/retherm/venv/bin/retherm-engine",
        "ExecStart=/opt/retherm/venv/bin/retherm-engin",
        "verify",
    ),
    (ENGINE, "ExecStart=/opt/retherm/venv/bin/retherm-engine", "ExecStart=retherm/venv/bin/retherm-engine", "verify"),
    (ENGINE, "\nRestart=no\n", "\nRestart=on-failure\n", "safety"),
    (ENGINE, "\nRestart=no\n", "\n", "safety"),
    (PLANT, "\nRestart=no\n", "\nRestart=always\n", "safety"),
    (ENGINE, "LimitMEMLOCK=infinity", "LimitMEMLOCK=64M", "safety"),
    (ENGINE, "--priority 80", "--priority 90", "safety"),
    (ENGINE, "--priority 80", "--priority 80 --no-realtime", "safety"),
    (ENGINE, "RestrictRealtime=no", "RestrictRealtime=yes", "safety"),
    (PLANT, "User=retherm", "User=root", "safety"),
    (CONSOLE, "User=retherm\n", "", "safety"),
    (CONSOLE, "--host 127.0.0.1", "--host 0.0.0.0 --allow-remote", "safety"),
    (LOGGER, "CPUAffinity=0-1", "CPUAffinity=0-2", "safety"),
    (
        "retherm.target",
        "retherm-console.service\n",
        "retherm-console.service\n[Install]\nWantedBy=multi-user.target\n",
        "safety",
    ),
    (CONSOLE, "PartOf=retherm.target", "PartOf=retherm.target\nOnFailure=retherm-engine.service", "safety"),
    (ENGINE, "Requires=retherm-multicast-route.service", "Requires=retherm-multicast-rout.service", "safety"),
    (ENGINE, "--priority 80", "--priorty 80", "options"),
    (ENGINE, "--priority 80", "--priority 100", "options"),
    (PLANT, "$RETHERM_PLANT_OPTS", "$RETHERM_PLANT_OPTS --tau 20", "options"),
    (LOGGER, "--split-mb=", "--split-megabytes=", "options"),
    (CONSOLE, "--port ${RETHERM_CONSOLE_PORT}", "--port 99999", "options"),
]


@pytest.mark.parametrize("unit,old,new,check", BROKEN, ids=[f"{c}-{u}-{i}" for i, (u, _o, _n, c) in enumerate(BROKEN)])
def test_a_broken_copy_is_caught(unit, old, new, check, build_dir, tmp_path):
    texts = load_texts()
    assert old in texts[unit], f"{unit} no longer has {old!r}: update the test"
    texts[unit] = texts[unit].replace(old, new, 1)
    env_text = ENV_FILE.read_text()
    if check == "verify":
        if not Path(SYSTEMD_ANALYZE).exists():
            pytest.skip("systemd-analyze not installed (Debian's systemd package)")
        problems = verify_problems(texts, env_text, tmp_path)
    elif check == "safety":
        problems = safety_problems(texts, env_text)
    else:
        problems = option_problems(texts, env_text)
    assert problems, f"{check} did not catch {unit}: {old!r} -> {new!r}"


def test_a_broken_environment_file_is_caught(build_dir):
    env_text = ENV_FILE.read_text()
    for old, new in (("?ttl=0", "?ttl=1"), ("239.255.76.67", "224.0.0.251")):
        assert safety_problems(load_texts(), env_text.replace(old, new)), (old, new)
    assert option_problems(load_texts(), env_text.replace("--tau-ms", "--tau-msec"))


def test_the_deployment_doc_names_every_file_it_installs():
    doc = DOC.read_text()
    for name in [*ALL_UNITS, "retherm.env", "limits.d/retherm.conf", "sysctl.d/60-retherm.conf"]:
        assert name in doc, f"docs/deployment.md does not mention {name}"
    assert "(this VM's before/after figures: see docs/host_check.md)" in doc
    assert "retherm-check-host" in doc


def test_the_lab_config_requires_the_interlocks(build_dir, tmp_path):
    """docs/deployment.md's lab config: the shipped config with deploy/interlock.toml appended is valid and
    requires the interlocks (the engine's own reader, retherm-engine --check)."""
    from retherm.processes import executable

    assert "interlock.toml" in DOC.read_text()
    lab = tmp_path / "controller.toml"
    lab.write_text((REPO / "config" / "paper_pid.toml").read_text() + (REPO / "deploy" / "interlock.toml").read_text())
    r = subprocess.run(
        [str(executable("retherm-engine")), "--config", str(lab), "--check"], capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 0, r.stderr
    cfg = core.LoadEngineConfigFile(str(lab))
    assert cfg.interlock.required and cfg.interlock.timeout_ms == 20.0 and cfg.interlock.arming_delay_ms == 1000.0
