"""End to end: the engine and the plant as two real processes over LCM udpm
(ttl=0, a test-only 239.255.x.y group and port), driven by the Python client."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import retherm._core as core
from retherm.aom_command_t import aom_command_t
from retherm.engine_status_t import engine_status_t
from retherm.processes import ProcessGroup, wait_until
from retherm.simulation import simulate_shot
from retherm.transport import EngineClient
from witnessed import assert_shot_safe, describe, measure, record, shot

pytestmark = pytest.mark.lcm

ROOT_CONFIG = Path(__file__).resolve().parents[2] / "config"
# A PID shot over LCM against the simulation of the same site with the shot's own measured dead time (its
# mean, as the actuation delay): benchmarks/bench_lcm_spread.py, 2026-12-21, the paper's three sites, 24 shots
# the witness saw no stall in: rise within 0.037 ms, M within 0.072 points (against lock-step: 0.25 ms, 0.36
# points). RISE_TOL_MS, M_TOL_PCT: about 3-4 times those (docs/testing.md).
RISE_TOL_MS, M_TOL_PCT = 0.15, 0.25


def start(group, url, config="config/paper_pid.toml", tau=20.0, kappa=0.553, plant=True):
    group.start_engine(config, url, extra=["--status-hz", "50"])
    if plant:
        group.start_plant(tau, kappa, url)
    client = EngineClient(url)
    client.wait_for_status(5.0)
    time.sleep(0.1)
    return client


def test_shot_end_to_end(build_dir, lcm_url, tmp_path, config, witness):
    cfg = core.LoadEngineConfigFile(str(config))

    def figures(out):
        # The step is locked to the probe, and the command reaches the laser some 0.1-0.3 ms after the step
        # (LCM both ways): the simulation is given the dead time the engine measured in this shot.
        timing = core.ShotSimulationOptions()
        timing.actuation_delay_us = float(out.dead_time.get("mean_us", float("nan")))
        assert timing.actuation_delay_us >= 0.0, f"no dead time measured: {out.dead_time}"
        sim = simulate_shot(cfg, 20.0, 0.553, 40.0, duration_ms=150.0, options=timing)
        rise = sim.engine_metrics.t_rise_ms
        assert out.t_rise_ms == pytest.approx(rise, abs=RISE_TOL_MS), (out.dead_time, out.timing)
        assert out.overshoot_pct == pytest.approx(sim.engine_metrics.overshoot_pct, abs=M_TOL_PCT), out.dead_time

    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config)
        out = shot(witness, client, 40.0, 150.0, figures, shot_id=7)
        client.spin(0.05)
        status = client.status
        codes = group.close()
    assert codes == {"plant": 0, "engine": 0}, [p.read_text() for p in tmp_path.glob("*.log")]
    assert out.shot_id == 7
    assert_shot_safe(client, out)
    tr = out.trace
    assert len(tr["t_ms"]) >= 150
    assert status.oa_samples > 0 and status.cycles > 0
    engine_log = (tmp_path / "engine.log").read_text()
    assert "shot 7 DONE" in engine_log


def test_plant_dies_mid_shot_engine_faults_with_laser_off(build_dir, lcm_url, tmp_path, witness):
    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, plant=False)
        plant = group.start_plant(15.0, 0.416, lcm_url)
        time.sleep(0.2)
        t0 = time.monotonic()
        client.request_shot(50.0, duration_ms=300.0, shot_id=11)
        client.spin(0.03)  # the shot is under way
        group.stop(plant)  # the probe goes silent
        res = client.wait_result(11, 3.0)
        t1 = time.monotonic()
        assert res is not None
        client.max_power_mw = 0.0
        client.spin(0.1)  # commands after the fault
        status = client.status
    # Safety, once: FAULT, the laser off after it, the fault latched with its reason.
    assert res.outcome == res.OUTCOME_FAULT
    assert client.max_power_mw == 0.0
    assert status.state == aom_command_t.STATE_FAULT and status.fault == res.fault
    assert status.fault_reason == res.reason
    # The kind: the silent probe's (the shipped 2 ms OA timeout). A host stall that held the engine's steps
    # apart beyond the shipped 5 ms step gap first is detected as what it is, a deadline fault: that answer is
    # accepted only when the witness, independent of the engine, saw the host stall during the shot (CI,
    # 2026-12-21: steps 7.6 ms apart after the plant had gone).
    if res.fault == engine_status_t.FAULT_DEADLINE:
        seen = witness.saw(t0 - 0.01, t1)
        assert seen, f"a deadline fault with no host stall the witness saw: {res.reason}"
        record("accepted", failure=f"deadline instead of oa_timeout: {res.reason}", why=describe(seen))
        return
    assert res.fault == engine_status_t.FAULT_OA_TIMEOUT, res.reason
    assert "no OA sample" in res.reason


def test_engine_dies_mid_shot_the_commands_lease_turns_laser_off(build_dir, lcm_url, tmp_path, config):
    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config, tau=40.0, kappa=1.0)
        engine = next(c for c in group.children if c.name == "engine")
        client.request_shot(45.0, duration_ms=500.0, shot_id=12)
        client.spin(0.06)
        engine.popen.kill()  # no last command: only the plant's watchdog can save the site
        engine.popen.wait()
        time.sleep(0.2)
        group.close()
    log = (tmp_path / "plant.log").read_text()
    # No last command: the lease of the one the laser was applying switched it off (test_lease_lcm: at its
    # exact instant), before the 5 ms watchdog, the last line.
    assert "lease: the command applied at" in log, log
    expiries = int(re.search(r"watchdog trips, (\d+) lease expiries", log).group(1))
    assert expiries >= 1  # a transport stall during the shot may add one


def test_invalid_shot_is_rejected_with_reason(build_dir, lcm_url, tmp_path, config):
    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config)
        out = client.shot(85.0, duration_ms=50.0)
        busy = client.shot(40.0, duration_ms=5000.0)
    assert out.outcome == "REJECTED"
    assert "shot.aim_c = 85 is invalid" in out.reason
    assert busy.outcome == "REJECTED"
    assert "shot.duration_ms = 5000 is invalid" in busy.reason


def test_abort_latches_until_reset(build_dir, lcm_url, tmp_path, config):
    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config)
        client.request_shot(40.0, duration_ms=500.0, shot_id=21)
        client.spin(0.05)
        client.abort()
        aborted = client.wait_result(21, 3.0)
        assert aborted is not None
        tool = subprocess.run(
            [sys.executable, "tools/shot.py", "--aim-c", "40", "--lcm-url", lcm_url],
            capture_output=True,
            text=True,
            timeout=30,
        )
        refused = client.shot(40.0, duration_ms=50.0)
        client.reset()
        client.spin(0.02)
        again = client.shot(40.0, duration_ms=50.0)
    assert aborted.outcome == aborted.OUTCOME_FAULT and aborted.reason == "aborted by the operator"
    assert aborted.n < 500
    assert refused.outcome == "REJECTED" and "send RESET first" in refused.reason
    # shot.py does not clear a latched fault unless told to (--reset)
    assert tool.returncode == 1 and "the engine is in FAULT (aborted" in tool.stderr
    assert again.outcome == "DONE", again.reason


def test_launch_starts_and_stops_everything(build_dir, lcm_url, tmp_path):
    # --allow-unfit-host: launch's host check finds a VM without PREEMPT_RT unfit to treat; the test runs anyway
    r = subprocess.run(
        [sys.executable, "tools/launch.py", "--lcm-url", lcm_url, "--run-s", "1.0", "--log", str(tmp_path / "logs")]
        + ["--allow-unfit-host"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "launch: stopped plant (0), engine (0), lcm-logger (0)" in r.stdout
    (log,) = (tmp_path / "logs").glob("retherm-*.lcmlog")
    assert log.stat().st_size > 1000
    left = subprocess.run(["pgrep", "-f", lcm_url.split("?")[0]], capture_output=True, text=True)
    assert left.stdout.strip() == "", "processes left behind: " + left.stdout


def test_launch_refuses_a_bad_config_or_site_as_bad_usage(build_dir, lcm_url, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT_CONFIG / "paper_pid.toml").read_text().replace("power_max_mw = 120.0", "power_max_mw = nan"))

    def launch(*argv):
        # --allow-unfit-host: past launch's host check on a host unfit to treat (this VM), to the usage checked here
        cmd = [sys.executable, "tools/launch.py", "--lcm-url", lcm_url, "--run-s", "1.0", "--allow-unfit-host", *argv]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=30)

    t0 = time.monotonic()
    r = launch("--config", str(bad))
    assert r.returncode == 2 and "limits.power_max_mw" in r.stderr and str(bad) in r.stderr, r.stderr
    assert "running" not in r.stdout and time.monotonic() - t0 < 5.0  # refused before anything started
    r = launch("--tau-ms", "nan")
    assert r.returncode == 2 and "tau" in r.stderr, r.stderr
    r = launch("--run-s", "nan")
    assert r.returncode == 2 and "--run-s nan" in r.stderr
    r = launch("--log", str(bad))  # a file where the recordings go
    assert r.returncode == 2 and "--log" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_shot_tool_end_to_end_and_without_engine(build_dir, lcm_url, tmp_path, config):
    csv = tmp_path / "trace.csv"
    with ProcessGroup(tmp_path) as group:
        start(group, lcm_url, config)
        r = subprocess.run(
            [
                sys.executable,
                "tools/shot.py",
                "--aim-c",
                "35",
                "--duration-ms",
                "80",
                "--out",
                str(csv),
                "--lcm-url",
                lcm_url,
            ],
            capture_output=True,
            text=True,
            timeout=30,
        )
        first = csv.read_text()

        def tool(*extra, aim="35"):
            argv = [sys.executable, "tools/shot.py", "--aim-c", aim, "--duration-ms", "80", "--lcm-url", lcm_url]
            return subprocess.run([*argv, *extra], capture_output=True, text=True, timeout=30)

        # An --out that cannot take the trace is refused before the shot is requested.
        again = tool("--out", str(csv))
        into_dir = tool("--out", str(tmp_path))
        # With --overwrite and a stdout closed before the result (| true), the trace is written all the same.
        piped = subprocess.run(
            ["bash", "-c", 'python "$@" | true; exit "${PIPESTATUS[0]}"', "bash", "tools/shot.py", "--aim-c", "36"]
            + ["--duration-ms", "80", "--lcm-url", lcm_url, "--out", str(csv), "--overwrite"],
            capture_output=True,
            text=True,
            timeout=30,
            env={**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"},
        )
        second = csv.read_text()
        # A duration the engine refuses comes back REJECTED with its reason (exit 1), not "no answer".
        nan = tool("--duration-ms", "nan")
        time.sleep(0.1)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "DONE" in r.stdout and "t_rise" in r.stdout
    head = first.splitlines()
    assert head[0] == "t_ms,temperature_c,power_mw,state,reference_c,dose"
    assert len(head) > 80
    assert again.returncode == 2 and "exists (give --overwrite" in again.stderr, again.stderr
    assert into_dir.returncode == 2 and "is a directory" in into_dir.stderr, into_dir.stderr
    assert csv.read_text() == second and second.splitlines()[0] == head[0] and second != first
    assert piped.returncode == 0 and "Traceback" not in piped.stderr, piped.stderr
    assert nan.returncode == 1 and "REJECTED" in nan.stdout and "duration" in nan.stdout, nan.stdout + nan.stderr
    log = (tmp_path / "engine.log").read_text()
    assert len(re.findall(r"shot \d+ DONE", log)) == 2, log  # the two refused --out never reached the engine
    r = subprocess.run(
        [sys.executable, "tools/shot.py", "--aim-c", "35", "--timeout-s", "0.3", "--lcm-url", lcm_url],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 3
    assert "no engine status" in r.stderr


def test_children_die_with_their_parent(build_dir, lcm_url, tmp_path):
    """Even a SIGKILL of the parent leaves no engine or plant behind (PR_SET_PDEATHSIG)."""
    script = (
        "import sys, time\n"
        "from retherm.processes import ProcessGroup\n"
        "g = ProcessGroup(sys.argv[2])\n"
        "g.start_engine('config/paper_pid.toml', sys.argv[1])\n"
        "g.start_plant(20.0, 0.5, sys.argv[1])\n"
        "print(' '.join(str(c.popen.pid) for c in g.children), flush=True)\n"
        "time.sleep(60)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script, lcm_url, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    pids = [int(p) for p in parent.stdout.readline().split()]
    assert len(pids) == 2
    time.sleep(0.3)
    parent.kill()
    parent.wait()
    parent.stdout.close()

    def gone(pid):
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split()[2] == "Z"  # a zombie is dead (its reaper was the parent)
        except FileNotFoundError:
            return True

    assert wait_until(lambda: all(gone(p) for p in pids), 5.0), pids


def test_engine_stopped_during_a_shot_reports_it_and_leaves_the_laser_off(
    build_dir, lcm_url, tmp_path, config, witness
):
    def run(i):
        d = tmp_path / f"attempt{i}"
        d.mkdir()
        with ProcessGroup(d) as group:
            client = start(group, lcm_url, config)
            engine = next(c for c in group.children if c.name == "engine")
            t0 = time.monotonic()
            client.request_shot(40.0, duration_ms=800.0, shot_id=31)
            client.spin(0.05)
            heating = client.last_aom is not None and client.last_aom.power_mw > 0.0
            rc = group.stop(engine)  # SIGINT, as Ctrl-C
            client.spin(0.2)
            res = client.result(31)
        return d, client, rc, res, heating, (t0 - 0.01, time.monotonic())

    def safety(a):
        d, client, rc, res, heating, _ = a
        assert heating, "the shot was not heating when the engine was stopped"
        assert rc == 0
        assert res is not None and res.outcome == res.OUTCOME_FAULT
        assert res.reason == "engine stopped during the shot"
        assert client.status.state == aom_command_t.STATE_FAULT  # the last status says FAULT
        # the engine's own last command switched the laser off
        assert client.last_aom.power_mw == 0.0 and client.last_aom.drive_level == 0.0

    def figures(a):
        # so the plant's watchdog had nothing to switch off, unless a host stall of more than its 5 ms
        # silenced the engine earlier
        log = (a[0] / "plant.log").read_text()
        assert ", 0 watchdog trips," in log, log

    measure(witness, run, figures, safety, window=lambda a: a[5])


def test_a_second_engine_on_the_same_transport_refuses_to_start(build_dir, lcm_url, tmp_path, config):
    with ProcessGroup(tmp_path) as group:
        start(group, lcm_url, config, plant=False)
        r = subprocess.run(
            [build_dir / "retherm-engine", "--config", config, "--lcm-url", lcm_url],
            capture_output=True,
            text=True,
            timeout=10,
        )
    assert r.returncode == 1
    assert "another engine (source id" in r.stderr and "not starting" in r.stderr


def test_foreign_aom_commands_fault_the_shot_and_the_plant_holds_the_laser_off(build_dir, lcm_url, tmp_path, config):
    from retherm.aom_command_t import aom_command_t

    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config, tau=20.0, kappa=0.553)
        client.request_shot(40.0, duration_ms=500.0, shot_id=41)
        # The rogue comes at the loop's start, so that the site's own shot cannot yet have reached the 40 degC
        # the check below allows (a fixed wait let a slow, TSan-built engine's rise overshoot first: 41.4).
        end = time.monotonic() + 1.0
        while time.monotonic() < end and not (
            client.last_aom is not None and client.last_aom.state == aom_command_t.STATE_CONTROLLING
        ):
            client.lc.handle_timeout(1)
        rogue = aom_command_t()
        rogue.source_id, rogue.drive_level, rogue.power_mw, rogue.state = 12345, 1.0, 150.0, 2
        for i in range(20):  # a rogue engine at full drive for 20 ms
            rogue.utime, rogue.seq = int(time.monotonic() * 1e6), i
            client.lc.publish("RETHERM_AOM_COMMAND", rogue.encode())
            time.sleep(0.001)
        res = client.wait_result(41, 3.0)
        assert res is not None
        client.spin(0.1)
        status = client.status
        group.close()
    assert res.outcome == res.OUTCOME_FAULT and res.fault == engine_status_t.FAULT_FOREIGN_COMMAND, res.reason
    assert "another engine publishes AOM commands" in res.reason
    assert status.foreign_commands >= 1
    log = (tmp_path / "plant.log").read_text()
    assert "AOM commands from two sources (12345); laser held off while both are active" in log
    assert ", 1 command-source conflicts;" in log
    # the site never saw full power: the rogue was never followed
    max_c = float(re.search(r"max temperature ([0-9.]+) degC", log).group(1))
    assert max_c < 40.0


def test_two_probes_on_one_transport_fault_the_shot(build_dir, lcm_url, tmp_path, config):
    with ProcessGroup(tmp_path) as group:
        client = start(group, lcm_url, config)
        client.request_shot(40.0, duration_ms=800.0, shot_id=51)
        client.spin(0.03)
        group.start_plant(40.0, 1.2, lcm_url, name="plant2")  # its pulse counter starts at 0 again
        res = client.wait_result(51, 3.0)
        assert res is not None
    assert res.outcome == res.OUTCOME_FAULT and res.fault == engine_status_t.FAULT_OA_SEQUENCE, res.reason
    assert "two probes on one transport" in res.reason
