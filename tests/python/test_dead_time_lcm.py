"""The loop's dead time over LCM: engine and plant as two processes over LCM udpm (ttl=0, a test-only group
and port), the plant standing in for a laser bridge 0.15 ms slower than the transport (--actuation-delay-us).

The engine measures the dead time from the bridge's reports (laser_monitor_t), the model-based controller
plans with it, and the plant's exact true temperature (plant_truth_t) judges every shot: at fast sites near
the hot edge of the band and small rises, where 120 mW heats ~10 degC/ms and an unplanned 0.4 ms was a large
share of the rise (issue 16), no shot goes more than 3 % of the rise + 0.3 degC over the aim. The refusals
use a 0.4 ms bridge. Beyond the config's bound the controller does not run, and the result says why."""

from __future__ import annotations

import os
import re
import time

import numpy as np
import pytest
from conftest import wait_for_dead_time, write_test_config
from retherm.processes import ProcessGroup
from retherm.transport import EngineClient
from witnessed import QUIET_S, QUIET_TIMEOUT_S, describe, measure, record, tsan_dead_time_handover

pytestmark = pytest.mark.lcm

# A bridge 0.15 ms slower than the transport (issue 16's standard case): on this VM the transport's own dead
# time is 0.2-0.3 ms mean with a p99 of 0.45-0.75 ms (docs/model_based.md), so 0.4 ms more puts the window's
# p99 past the model's 0.95 ms in most shots and the engine, as it must, runs them on the PID
# (benchmarks/bench_dead_time_lcm.py measures 0, 150 and 400 us). 0.25 ms left no margin: a shot whose
# transport p99 reached 0.77 ms without a stall the witness saw was handed to the PID (CI, 2026-12-21). 0.15 ms
# keeps the plan within the model and the test about the plan.
DELAY_US = 150.0
# An engine built with a sanitizer (make sanitize) takes longer per step, and its step is part of the dead time
# (seen under ASan with the 0.25 ms bridge: a p99 of 995 us; a TSan engine alone: 0.6-0.8 ms p99): the bridge is
# made slower by less, so that the test stays about the plan; a TSan engine's hand-over for a dead time beyond
# the model is measured again (witnessed.tsan_dead_time_handover).
if os.environ.get("RETHERM_SANITIZED") == "address":
    DELAY_US = 100.0
elif os.environ.get("RETHERM_SANITIZED"):
    DELAY_US = 50.0
# Fast sites at the hot edge of the band (Eq. 4 + 0.2 degC/mW) and the small rises.
SITES = [(7.27, 0.686), (10.0, 0.733), (15.0, 0.82)]
AIMS = (30.0, 35.0)


def config(tmp_path, name="model_based.toml", **model_based) -> str:
    path = write_test_config(tmp_path / name, "model_based.toml")
    text = path.read_text()
    for key, value in model_based.items():
        text, n = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
        if n == 0:
            text = text.replace("[model_based]\n", f"[model_based]\n{key} = {value}\n")
    path.write_text(text)
    return str(path)


def treat(client, aim, shot_id):
    """One shot; its result and the plant's exact true peak from the request to 20 ms after the result."""
    client.truth_reset()
    out = client.shot(aim, 100.0, shot_id=shot_id, start_temperature_c=20.0)
    client.spin(0.02)
    return out, client.truth_max_c


ATTEMPTS = 6  # per site and aim, each repeat only after a host stall the witness saw during the attempt


def test_a_slower_bridge_is_measured_and_planned_for(build_dir, lcm_url, tmp_path, witness):
    # The bound at 900 us (the shipped 850 leaves the bridge 600 us of transport, which a loaded host's p99
    # exceeds at times: the PID then rightly runs the shot, and this test is about the plan).
    cfg = config(tmp_path, max_dead_time_us=900)
    accepted, defects, witnessed = [], [], []
    if True:  # the session's witness (conftest.witness)
        for i, (tau, kappa) in enumerate(SITES):
            with ProcessGroup(tmp_path / f"site{i}") as group, EngineClient(lcm_url) as client:
                group.start_engine(cfg, lcm_url)
                client.wait_for_status(5.0)
                group.start_plant(
                    tau,
                    kappa,
                    lcm_url,
                    noise_c=0.5,
                    seed=i + 1,
                    extra=["--actuation-delay-us", DELAY_US, "--publish-truth"],
                )
                client.spin(0.3)
                for j, aim in enumerate(AIMS):
                    limit = 0.03 * (aim - 20.0) + 0.3
                    for attempt in range(ATTEMPTS):
                        t0 = time.monotonic()
                        plannable = wait_for_dead_time(client, max_us=900.0, timeout_s=5.0)
                        out, peak_c = treat(client, aim, 100 * i + 10 * j + attempt + 1)
                        seen = witness.saw(t0 - 0.01, time.monotonic())
                        # Safety, whatever the host did: never above the limit, nothing non-finite.
                        assert client.max_power_mw <= 120.0 and not client.nonfinite_power
                        assert 0.0 <= out.peak_power_mw <= 120.0
                        over = peak_c - aim
                        tm = out.timing or {}
                        what = (
                            f"tau {tau}, kappa {kappa}, aim {aim}: {out.outcome} {out.controller}, over {over:.2f}"
                            f" degC (limit {limit:.2f}); {out.controller_reason} {out.reason}; the shot's own"
                            f" timing: {tm.get('steps_on_clock')} steps on the backstop, sample age max"
                            f" {tm.get('sample_age_max_us', 0):.0f} us, dead time p99"
                            f" {out.dead_time.get('p99_us', 0):.0f} us, {out.dead_time.get('late')} late"
                        )
                        good = out.outcome == "DONE" and out.controller == "model_based" and over <= limit
                        client.reset()
                        client.spin(8 * tau * 1e-3)
                        if good:
                            accepted.append((tau, kappa, aim, out, over))
                            break
                        excuse = tsan_dead_time_handover(out)
                        if not seen and plannable and not excuse:
                            defects.append(what)  # no host stall to explain it: judged at once
                            break
                        witnessed.append(f"{what}; {excuse or describe(seen)}")
                        record(
                            "repeat",
                            attempt=attempt + 1,
                            attempts=ATTEMPTS,
                            failure=what,
                            stalls=len(seen),
                            longest_us=max((s[1] for s in seen), default=0.0),
                            slow_build=excuse,
                        )
                        witness.wait_quiet(QUIET_S, QUIET_TIMEOUT_S)  # not inside the same burst of stalls
                assert group.close() == {"engine": 0, "plant": 0}
    print("\n".join(["attempts a host stall explains:", *witnessed]) if witnessed else "no attempt repeated")
    assert not defects, defects
    assert len(accepted) == len(SITES) * len(AIMS), f"every attempt of some shots met a host stall: {witnessed}"
    for _tau, _kappa, _aim, out, _over in accepted:
        # The engine measured the bridge: the dead time includes the bridge, and the plan held its window.
        d = out.dead_time
        assert d["mean_us"] >= DELAY_US and d["observations"] >= 32, d
        assert d["planned_lo_us"] <= d["planned_us"] <= d["planned_hi_us"], d
        assert d["planned_hi_us"] >= DELAY_US + 20.0, d


def test_a_dead_time_beyond_the_bound_is_refused_with_its_reason(build_dir, lcm_url, tmp_path, witness):
    pid = config(tmp_path, "bound_pid.toml", max_dead_time_us=300)
    reject = config(tmp_path, "bound_reject.toml", max_dead_time_us=300, dead_time_policy='"reject"')
    # The engine judges the window of its last 256 commands (~0.3 s): a host stall in it makes the dead time
    # irregular (over 5 % of the commands late), which refuses the controller too, with that reason. The
    # reason is a figure of the host's timing: measured again only after the witness saw a stall in the window.
    above = "above model_based.max_dead_time_us 300"

    def run(path, cfg, shot_id):
        def one(i):
            with ProcessGroup(tmp_path / f"{path}{i}") as group, EngineClient(lcm_url) as client:
                group.start_engine(cfg, lcm_url)
                client.wait_for_status(5.0)
                group.start_plant(10.0, 0.6, lcm_url, noise_c=0.5, extra=["--actuation-delay-us", 400.0])
                client.spin(0.4)
                t0 = time.monotonic() - 0.35  # the engine's window of 256 commands before the request
                aom_before = client.max_power_mw
                out = client.shot(35.0, 60.0, shot_id=shot_id, start_temperature_c=20.0)
                client.spin(0.1)
                heard = (aom_before, client.max_power_mw, client.nonfinite_power)
                assert group.close() == {"engine": 0, "plant": 0}
            return out, heard, (t0, time.monotonic())

        return one

    def pid_safe(a):
        out, (_, max_mw, nonfinite), _ = a
        assert out.outcome == "DONE", (out.outcome, out.reason)
        assert out.controller == "pid_dead_time", (out.controller, out.controller_reason)  # never the model
        assert 0.0 < max_mw <= 120.0 and not nonfinite

    def pid_reason(a):
        out = a[0]
        assert above + ": the PID runs the shot" in out.controller_reason, out.controller_reason
        return out

    out = measure(witness, run("p", pid, 1), pid_reason, pid_safe, window=lambda a: a[2])
    assert np.isnan(out.dead_time["planned_hi_us"]) and out.dead_time["mean_us"] >= 400.0

    def reject_safe(a):
        out, (before_mw, max_mw, _), _ = a
        assert out.outcome == "REJECTED", (out.outcome, out.reason)
        assert 'dead_time_policy = "reject"' in out.reason, out.reason
        assert max_mw == before_mw == 0.0  # nothing was emitted

    def reject_reason(a):
        assert above in a[0].reason, a[0].reason
        return a[0]

    measure(witness, run("r", reject, 2), reject_reason, reject_safe, window=lambda a: a[2])
