"""The model-based controller end to end: engine and plant as two processes over
LCM udpm (ttl=0, a test-only group and port), one shot on a noisy plant."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import retherm._core as core
from conftest import RELAXED_LEASE_MAX_MS, wait_for_dead_time
from retherm.processes import ProcessGroup
from retherm.simulation import simulate_shot
from retherm.transport import EngineClient
from witnessed import assert_shot_safe, measure, shot_window, tsan_dead_time_handover

pytestmark = pytest.mark.lcm


def first_at(t_ms, temperature_c, level_c):
    i = np.flatnonzero((t_ms >= 0) & (temperature_c >= level_c))
    return t_ms[i[0]] if i.size else np.inf


def test_model_based_shot_over_lcm(build_dir, lcm_url, tmp_path, witness):
    # The shipped config with the OA timeout and step gap relaxed as in
    # test_integration_lcm.py: host stalls of this shared VM must not fault the shot.
    text = Path("config/model_based.toml").read_text()
    assert 'type = "model_based"' in text
    config = tmp_path / "model_based_test.toml"
    config.write_text(
        text.replace("oa_timeout_ms = 2.0", "oa_timeout_ms = 20.0")
        .replace("step_gap_max_ms = 5.0", "expired_lease_is_fault = false\nstep_gap_max_ms = 50.0")
        .replace(
            "irradiation_max_ms = 1000.0", f"command_lease_max_ms = {RELAXED_LEASE_MAX_MS}\nirradiation_max_ms = 1000.0"
        )
    )
    tau, kappa, aim = 22.0, 0.837, 40.0
    rise = aim - 20.0
    cfg = core.LoadEngineConfigFile(str(config))
    # The reference: the same site, noise and seed in the simulation, with the loop's typical timing on this VM
    # (a dead time of 0.25 ms, +-0.1 ms jitter, docs/model_based.md): the plan widens with the dead time it
    # measures, so the approach is a little slower than lock-step.
    timing = core.ShotSimulationOptions()
    timing.actuation_delay_us, timing.actuation_jitter_us = 250.0, 100.0
    sim = simulate_shot(cfg, tau, kappa, aim, duration_ms=150.0, noise_c=0.5, seed=5, options=timing)

    def run(i):
        """A fresh pair of processes; the shot once the engine has measured a dead time it may plan with."""
        with ProcessGroup(tmp_path / f"a{i}") as group:
            group.start_engine(config, lcm_url, extra=["--status-hz", "50"])
            group.start_plant(tau, kappa, lcm_url, noise_c=0.5, seed=5)
            client = EngineClient(lcm_url)
            client.wait_for_status(5.0)
            time.sleep(0.1)
            plannable = wait_for_dead_time(client)  # the controller's precondition, not a repeat
            out = client.shot(aim, 150.0, shot_id=11)
            client.spin(0.05)
            codes = group.close()
        return client, out, codes, plannable

    def safety(a):
        client, out, codes, _ = a
        assert codes == {"plant": 0, "engine": 0}, codes
        assert_shot_safe(client, out, healthy=True)

    def figures(a):
        _, out, _, plannable = a
        assert plannable, "the dead time stayed above the bound for 10 s"
        assert out.outcome == "DONE", out.reason
        # The result says which controller ran: the model-based one, with the dead time it measured.
        assert out.controller == "model_based", out.controller_reason
        tr = out.trace
        # The heating phase at full power is steep: 95 % of the rise is crossed within a few ms of the
        # simulation. Measured 2026-12-21 on this VM: over LCM 6-10 ms (24 Release shots, 8 TSan), the simulation
        # 5-8 ms over 40 noise and timing seeds; the slowest (9-10 ms) had a dead-time p99 of 0.47-0.81 ms, which
        # the plan widens for. Never earlier than full power allows, at most 5 ms later (a step beyond the worst seen).
        t_lcm = first_at(tr["t_ms"], tr["temperature_c"], 20.0 + 0.95 * rise)
        t_sim = first_at(sim.t_ms, sim.measured_temperature_c, 20.0 + 0.95 * rise)
        assert t_sim - 2.0 <= t_lcm <= t_sim + 5.0, (t_lcm, t_sim, out.timing, out.dead_time)
        # The hold: the measured mean from 40 ms on within 1 % of the rise of the aim.
        hold = tr["temperature_c"][tr["t_ms"] >= 40.0]
        assert abs(np.mean(hold) - aim) < 0.01 * rise, out.timing
        assert np.nanmax(tr["temperature_c"]) < aim + 0.05 * rise + 1.0, out.timing  # noise 0.5 / sqrt(3) included
        return out

    # A ThreadSanitizer engine's slow step is part of the dead time, near the model's bound: its hand-over to
    # the PID for that reason is measured again (witnessed.tsan_dead_time_handover); any other build needs a stall.
    out = measure(
        witness,
        run,
        figures,
        safety,
        window=lambda a: shot_window(a[1]),
        slow_build=lambda a: tsan_dead_time_handover(a[1]),
    )
    # What it learned of the site (not a timing figure: judged once).
    assert np.isnan(out.fallback_ms)
    assert 0.5 * tau < out.estimated_tau_ms < 2.0 * tau
    assert 0.5 * kappa < out.estimated_kappa_c_per_mw < 2.0 * kappa
