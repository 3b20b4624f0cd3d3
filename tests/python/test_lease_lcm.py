"""The command lease over LCM: each aom_command_t carries how long the laser may apply it (valid_for_us), and
the bridge (retherm-plant) switches the laser off when it expires without a successor, long before its 5 ms
watchdog. The engine is stopped (SIGSTOP) in the full-power rise of the model-based controller at a fast, hot
site; the plant's exact true temperature (plant_truth_t) says what the tissue saw.

Safety, checked on every attempt and never repeated: the laser off exactly at the last command's lease (the
plant's log: applied + valid_for_us), no later than the watchdog; and when the engine is continued, the shot
ends in FAULT (deadline: the step came after the lease), laser off. Figure (measured again only after a stall
the witness saw): the true peak is lower than with a bridge that ignores the lease (--ignore-lease)."""

from __future__ import annotations

import re
import signal
import time

import pytest
from conftest import wait_for_dead_time, write_test_config
from retherm.aom_command_t import aom_command_t
from retherm.engine_status_t import engine_status_t
from retherm.processes import ProcessGroup
from retherm.transport import EngineClient
from witnessed import measure

pytestmark = pytest.mark.lcm

TAU_MS, KAPPA, AIM_C = 10.0, 0.73, 55.0  # near the band's hot, fast edge: ~9 degC/ms at 120 mW
STOP_S = 0.01  # 10 ms: beyond the lease and the 5 ms watchdog, inside the test config's OA timeout and step gap
LEASE = re.compile(r"lease: the command applied at (\d+) us expired without a successor, laser off at (\d+) us")


def stopped_shot(group, client, engine, shot_id):
    """A shot whose engine is stopped at its first CONTROLLING command of more than 100 mW for STOP_S, then
    continued. Returns (the last command heard before the stop, the result, the true peak)."""
    wait_for_dead_time(client)  # a precondition: the model-based controller plans the shot (see conftest)
    client.truth_reset()
    client.request_shot(AIM_C, duration_ms=100.0, shot_id=shot_id)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        client.lc.handle_timeout(1)
        a = client.last_aom
        if a is not None and a.state == aom_command_t.STATE_CONTROLLING and a.power_mw > 100.0:
            engine.popen.send_signal(signal.SIGSTOP)
            break
    else:  # a figure, not a safety failure: measured again only after a stall the witness saw
        res = client.wait_result(shot_id, 1.0)
        return None, res, client.truth_max_c
    client.spin(STOP_S)
    last = client.last_aom  # the engine's last command before it froze (the signal may land a step late)
    engine.popen.send_signal(signal.SIGCONT)
    res = client.wait_result(shot_id, 3.0)
    client.spin(0.05)
    return last, res, client.truth_max_c


def one_stop(tmp_path, lcm_url, plant_extra, shot_id):
    """An engine and a plant (with `plant_extra`), one stopped shot; (last command, result, true peak, plant log,
    the final AOM command heard)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    config = write_test_config(tmp_path / "model_based_test.toml", source="model_based.toml")
    # The shipped rule, not the suite's relaxed one: a step after an expired lease is a fault.
    config.write_text(config.read_text().replace("expired_lease_is_fault = false", "expired_lease_is_fault = true"))
    with ProcessGroup(tmp_path) as group:
        group.start_engine(config, lcm_url)
        group.start_plant(TAU_MS, KAPPA, lcm_url, extra=["--publish-truth", *plant_extra])
        engine = next(c for c in group.children if c.name == "engine")
        client = EngineClient(lcm_url)
        client.wait_for_status(5.0)
        client.spin(0.5)  # the engine measures the loop's dead time before it plans a model-based shot
        last, res, peak = stopped_shot(group, client, engine, shot_id)
        final = client.last_aom
        group.close()
    return last, res, peak, (tmp_path / "plant.log").read_text(), final


def test_a_stopped_engines_last_command_expires_at_its_lease_not_the_watchdog(build_dir, lcm_url, tmp_path, witness):
    def run(i):
        leased = one_stop(tmp_path / f"lease{i}", lcm_url, [], 40 + i)
        held = one_stop(tmp_path / f"held{i}", lcm_url, ["--ignore-lease"], 50 + i)
        return leased, held

    def stopped(a):
        for last, res, *_ in a:
            if last is None:  # the engine was never stopped: no full-power command (the PID ran the shot)
                how = f"{res.outcome} {res.reason!r}, {res.controller_used} {res.controller_reason!r}" if res else ""
                raise AssertionError(f"no full-power command within 1 s of the request: {how}")

    def safety(a):
        if any(last is None for last, *_ in a):
            return  # nothing was stopped; the suite's other tests check such shots
        (last, res, _peak, log, final), (h_last, h_res, _h_peak, h_log, h_final) = a
        for r, f in ((res, final), (h_res, h_final)):
            assert r is not None, "no result"
            # The step after the stop came after the lease (or the step gap): FAULT, laser off.
            assert r.outcome == r.OUTCOME_FAULT and r.fault == engine_status_t.FAULT_DEADLINE, r.reason
            assert f is not None and f.power_mw == 0.0, "the laser not off after the fault"
        assert last.valid_for_us > 0, "a command of power without a lease"
        m = LEASE.search(log)
        assert m, log
        applied_us, off_us = int(m.group(1)), int(m.group(2))
        # Off at the exact instant of the last command's lease (the plant integrates the site exactly and
        # switches then), before the 5 ms watchdog, which never tripped.
        assert off_us - applied_us == pytest.approx(last.valid_for_us, abs=1), (applied_us, off_us, last.valid_for_us)
        assert last.valid_for_us < 5000
        assert "watchdog: no AOM command" not in log, log
        assert "lease" in res.reason, res.reason
        # A bridge that ignores the lease: the watchdog is the last line.
        assert "watchdog: no AOM command for 5 ms" in h_log and not LEASE.search(h_log), h_log

    def figures(a):
        stopped(a)
        (last, _res, peak, _log, _final), (_h_last, _h_res, h_peak, _h_log, _h_final) = a
        # What the lease is worth: the same stop heats through to the watchdog without it.
        print(
            f"stopped at {last.power_mw:.0f} mW: lease {last.valid_for_us} us, true peak {peak:.2f} degC; "
            f"ignoring the lease {h_peak:.2f} degC"
        )
        assert peak < h_peak - 2.0, (peak, h_peak, last.valid_for_us)
        return a

    measure(witness, run, figures, safety)
