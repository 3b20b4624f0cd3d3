"""Shared fixtures: the build directory, free multicast ports for LCM tests."""

from __future__ import annotations

import os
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
    """A udpm URL on a test-only group and a random free port, ttl=0 (never leaves the host):
    transport.free_lcm_url."""
    from retherm.transport import free_lcm_url

    return free_lcm_url("239.255.76.68")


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


RELAXED_LEASE_MAX_MS = 4.9


def write_test_config(path: Path, source: str = "paper_pid.toml", source_dir: Path | None = None) -> Path:
    """Write a shipped config (config/`source`, the paper's by default; from
    `source_dir` if given, e.g. an installed package's configs) with a
    20 ms OA timeout instead of 2 ms, a 50 ms step-gap limit instead of 5 ms
    a step after an expired command lease not a fault
    (supervisor.expired_lease_is_fault; the bridge still switches the laser
    off at the lease) and the lease's maximum just below the bridge's 5 ms
    watchdog (RELAXED_LEASE_MAX_MS, not 4 ms: a ThreadSanitizer engine holds
    up 4-5 ms, unseen by the witness, often enough that 4 ms leases cut the
    laser between its commands at the hold and moved a campaign's M by 2.6
    points in CI; at full power the lease is physics', far shorter) to `path`.

    On this shared 2-core VM without a real-time kernel, host stalls of several
    ms happen (docs/performance.md measured up to 100 ms) and the shipped
    limits then, rightly, fault the shot. Tests that need a shot to finish must
    not depend on the host being quiet; the limits themselves are tested with
    the shipped values in test_plant_dies_mid_shot_engine_faults_with_laser_off
    and in the C++ tests.
    """
    text = (Path(source_dir or REPO / "config") / source).read_text()
    assert "oa_timeout_ms = 2.0" in text and "step_gap_max_ms = 5.0" in text
    path.write_text(
        text.replace("oa_timeout_ms = 2.0", "oa_timeout_ms = 20.0")
        .replace("step_gap_max_ms = 5.0", "expired_lease_is_fault = false\nstep_gap_max_ms = 50.0")
        .replace(
            "irradiation_max_ms = 1000.0", f"command_lease_max_ms = {RELAXED_LEASE_MAX_MS}\nirradiation_max_ms = 1000.0"
        )
    )
    return path


# This VM's host stalls in bursts: for a minute or two, several times a second by more than
# 0.5 ms (docs/performance.md: 597 such stalls in one 30 s run on an idle machine, against 48
# in the next). A process test started inside a burst has every shot hit. So each test over
# LCM first waits, up to QUIET_WAIT_S, until the session's witness has seen no stall for
# QUIET_S. The waits of one pytest process (one ctest suite) add up to QUIET_BUDGET_S at most,
# so that a host noisy all along makes make test slower by minutes, never by hours. Nothing is
# judged more leniently; a host that does not calm is said and the test runs anyway.
QUIET_S, QUIET_WAIT_S, QUIET_BUDGET_S = 0.5, 10.0, 30.0
_quiet_waited_s = [0.0]


@pytest.fixture(autouse=True)
def quiet_host(request):
    """Before a test over LCM (marked lcm): start the session's witness and wait for a quiet host."""
    if request.node.get_closest_marker("lcm") is None:
        yield
        return
    import time

    w = request.getfixturevalue("witness")
    t0 = time.monotonic()
    if not w.wait_quiet(QUIET_S, min(QUIET_WAIT_S, max(0.0, QUIET_BUDGET_S - _quiet_waited_s[0]))):
        print(f"the host stayed noisy (the witness saw {len(w.saw(t0, time.monotonic()))} stalls); the test runs")
    _quiet_waited_s[0] += time.monotonic() - t0
    yield


from retherm.witness import HostWitness  # noqa: E402 - the tests' independent witness of host stalls
from witnessed import HOST_STALL_FAULTS, record  # noqa: E402,F401 - the repeat rule (tests/python/witnessed.py)

_session_witness: list = []


@pytest.fixture(scope="session")
def witness():
    """The pytest process's host-stall witness (retherm.witness.HostWitness: one SCHED_FIFO sleeper per CPU),
    running from the first test that asks for it to the end of the session: the evidence the repeat rule
    (witnessed.measure) asks for. It must run real-time where the engine does (as root)."""
    with HostWitness() as w:
        if os.geteuid() == 0:
            assert w.realtime, "the witness could not run SCHED_FIFO as root"
        _session_witness.append(w)
        yield w


def wait_for_dead_time(client, max_us: float = 850.0, margin_us: float = 10.0, timeout_s: float = 10.0) -> bool:
    """Wait (up to `timeout_s`) until the engine's status shows a measured dead time the model-based controller
    may plan with (p99 + margin <= max, [model_based] of the shipped config, and at most half the engine's
    share of late commands, DeadTimeEstimate.kLateShareMax, so that a few more before the request do not tip
    it): a precondition of a test that is about that controller, not a repeat. A loaded host pushes the
    window's p99 over the bound for a while, or makes commands late (loopback delivery deferred to a kernel
    thread the host-stall witness does not see); the engine then rightly hands the shot to the PID. Returns
    whether it came."""
    import time

    from retherm._core import DeadTimeEstimate

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        st = client.wait_for_status(2.0)
        d = st.dead_time
        regular = d.late <= 0.5 * DeadTimeEstimate.kLateShareMax * d.observations
        if d.observations >= 32 and d.p99_us + margin_us <= max_us and regular:
            return True
        client.spin(0.1)
    return False


def shot_result_message(
    shot_id,
    outcome,
    trace=None,
    *,
    utime=0,
    aim_c=40.0,
    fault=0,
    reason="",
    controller_reason="",
    sample_age_max_us=0.0,
):
    """A shot_result_t as the engine publishes it, with fixed metrics (t_rise 31.25 ms, M 7.5 %,
    T_ratio 100.25 %, peak power 61.5 mW) and `trace` (dict of t_ms, temperature_c, reference_c,
    power_mw, state; None: empty)."""
    import math

    from retherm.loop_timing_t import loop_timing_t
    from retherm.shot_result_t import shot_result_t

    m = shot_result_t()
    m.utime, m.shot_id, m.outcome, m.aim_c = utime, shot_id, outcome, aim_c
    m.t_rise_ms, m.overshoot_pct, m.t_ratio_pct = 31.25, 7.5, 100.25
    m.peak_temperature_c, m.peak_power_mw, m.energy_mj = 43.0, 61.5, 5.0
    m.fault, m.reason = fault, reason
    m.controller_used, m.controller_reason = shot_result_t.CONTROLLER_PID, controller_reason
    m.fallback_ms = m.estimated_tau_ms = m.estimated_kappa_c_per_mw = math.nan
    m.timing = loop_timing_t()
    m.timing.sample_age_max_us = sample_age_max_us
    m.n = len(trace["t_ms"]) if trace else 0
    for key in ("t_ms", "temperature_c", "reference_c", "power_mw"):
        setattr(m, key, [float(v) for v in trace[key]] if m.n else [])
    m.state = [int(v) for v in trace["state"]] if m.n else []
    m.omega = [float(v) for v in trace.get("dose", [0.0] * m.n)] if m.n else []
    return m


def campaign_plan_with_a_bad_site(argv: list[str]):
    """tools/campaign.py's checked plan of 2 sites of the paper's band at 40 degC (`argv` adds the mode, --out and
    the configs), then a site out of the plant's range as if it had passed the checks: a failure mid-run, of the
    real plant (it exits) or of the engine's own code in simulation. (args, plan, argv) for cli.run_plan."""
    from retherm.campaign import cli, sites

    argv = ["--sites", "2", "--aims", "40", "--no-progress", "--no-report", *argv]
    args = cli.parser().parse_args(argv)
    plan = cli._plan(args)
    plan.sites.append(sites.Site("bad", 20000.0, 0.5))
    return args, plan, argv


# --- What a run did, for the summary of make test (tools/test_summary.py) and for CI -----------------------
# Every skip is recorded with its reason; with RETHERM_NO_SKIPS=1 (.ci/run: root and the full set-up, where
# every test can run) a skip fails the run. The counts of each pytest process go to $RETHERM_TEST_EVENTS.
NO_SKIPS_ENV = "RETHERM_NO_SKIPS"
_outcomes = {"passed": 0, "failed": 0, "skipped": 0}
_skips: list[tuple[str, str]] = []


def _skip_reason(report) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2]).removeprefix("Skipped: ")
    return str(longrepr)


def pytest_runtest_logreport(report):
    if report.skipped and report.when in ("setup", "call"):
        _outcomes["skipped"] += 1
        _skips.append((report.nodeid, _skip_reason(report)))
    elif report.failed:
        _outcomes["failed"] += 1
    elif report.passed and report.when == "call":
        _outcomes["passed"] += 1


def pytest_collectreport(report):
    if report.skipped:  # a whole module skipped (pytest.importorskip at import)
        _outcomes["skipped"] += 1
        _skips.append((report.nodeid, _skip_reason(report)))
    elif report.failed:
        _outcomes["failed"] += 1


def pytest_sessionfinish(session, exitstatus):
    import json

    for nodeid, reason in _skips:
        record("skip", test=nodeid, reason=reason)
    stalls = [len(w.stalls) for w in _session_witness]
    record("session", test="", suite=[str(a) for a in session.config.args], **_outcomes, witness_stalls=sum(stalls))
    if _skips and os.environ.get(NO_SKIPS_ENV) == "1":
        print(f"\n{NO_SKIPS_ENV}=1: no test may skip here:", json.dumps(_skips, indent=1))
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
