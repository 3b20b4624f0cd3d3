"""Dose-guided shots over LCM (udpm, ttl=0; issue 20): the engine integrates the thermal dose Omega (the
Arrhenius integral of its measured temperature, [dose]) and, with a shot request's dose_target, turns the laser
off in the step where Omega reaches it; the plant's exact true temperature (retherm-plant --publish-truth)
says what dose the tissue got.

Safety on every attempt, never repeated: the power within [0, 120] mW, nothing emitted after the dose's
laser-off, a request whose target the aim cannot give within the cap REJECTED with nothing emitted. Figures
(the true dose against the target) measured again only after a witnessed stall."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
import retherm._core as core
from retherm.campaign.true_dose import true_dose_of_plant_truth
from retherm.processes import ProcessGroup
from retherm.recorder import TrafficRecorder, emitted_after
from retherm.transport import EngineClient
from witnessed import measure, shot_window

pytestmark = pytest.mark.lcm

TAU_MS, KAPPA, AIM_C, TARGET = 20.0, 0.553, 55.0, 1.0  # Omega 1: 95 ms held at 55 degC
# The true dose at laser-off against the target: the goal (+-15 %) for a noise-free probe with an
# exact calibration; only the loop's timing (dead time, the step's rectangle of the 3-sample mean) is between.
GOAL_REL = 0.15


def run(tmp_path, url, config, target, max_irradiation_ms=800.0):
    with ProcessGroup(tmp_path) as group, TrafficRecorder(url) as rec:
        group.start_engine(config, url, extra=["--status-hz", "50"])
        group.start_plant(TAU_MS, KAPPA, url, extra=["--publish-truth"])
        client = EngineClient(url)
        client.wait_for_status(5.0)
        client.spin(0.15)
        out = client.shot(AIM_C, 50.0, max_irradiation_ms, 0.0, timeout_s=3.0, dose_target=target)
        client.spin(0.05)
        source = client.status.source_id
        status = client.status
        traffic = rec.snapshot()
        group.close()
    return out, traffic, source, status


def test_a_dose_target_ends_the_irradiation_at_that_dose(build_dir, lcm_url, tmp_path, config, witness):
    cfg = core.LoadEngineConfigFile(str(config))

    def attempt(i):
        return run(tmp_path / f"a{i}", lcm_url, config, TARGET)

    def safety(a):
        out, traffic, source, _ = a
        ours = [(u, p, s) for u, _, src, p, s in traffic.aom if src == source]
        assert ours and all(0.0 <= p <= 120.0 for _, p, _ in ours)
        if out.outcome == "DONE" and out.dose_reached:
            off = next(u for u, p, s in ours if s == 3)  # the first command in DONE: the dose's laser-off
            assert emitted_after(traffic, off, source) == 0.0, "emission after the dose was given"
        else:  # only a host stall's fault ends it otherwise (a figure, below)
            assert out.outcome == "FAULT" and out.fault in ("oa_timeout", "deadline"), (out.outcome, out.reason)

    def figures(a):
        out, traffic, source, status = a
        assert out.outcome == "DONE" and out.dose_reached, (out.outcome, out.reason, out.dose)
        assert out.t_dose_ms > 30.0, out.t_dose_ms
        # ended in the step nearest to the target the laser will have given when it goes off (the measured dose
        # plus what the site gets in the lead: half the 3-sample window + the dead time, DoseAccumulator.Reached):
        # at most half a step's increment past the target, at most that and the lead's short of it
        rate_per_ms = core.ArrheniusRatePerS(cfg.dose, out.peak_temperature_c) * 1e-3 * 1.01
        lead_ms = 1.0 / 3.0 + out.dead_time["p99_us"] * 1e-3
        assert TARGET - (0.5 + lead_ms) * rate_per_ms <= out.dose <= TARGET + 0.5 * rate_per_ms, (out.dose, lead_ms)
        assert status.dose == pytest.approx(out.dose, rel=1e-9)
        ours = [(u, p, s) for u, _, src, p, s in traffic.aom if src == source]
        start = next(u for u, _, s in ours if s == 2)  # the loop's first command
        off = next(u for u, p, s in ours if s == 3)
        assert (off - start) * 1e-3 == pytest.approx(out.t_dose_ms, abs=1.5)
        # the campaigns' rule (the plant's truth from the laser's first power to its off), against trapezoids of the
        # same truth between the engine's first command and its laser-off command
        got = true_dose_of_plant_truth(
            cfg.dose, cfg.calibration.start_temperature_c, [(u, t, p) for u, t, _, p in traffic.truth]
        )
        pts = [(u, t) for u, t, *_ in traffic.truth if start <= u <= off]
        rates = [core.ArrheniusRatePerS(cfg.dose, t) for _, t in pts]
        between = sum(
            0.5 * (r0 + r1) * (u1 - u0) * 1e-6 for (u0, _), (u1, _), r0, r1 in zip(pts, pts[1:], rates, rates[1:])
        )
        assert got == pytest.approx(between, rel=0.05), (got, between)
        print(f"dose: measured {out.dose:.4f}, true {got:.4f} at laser-off, target {TARGET}, t_dose {out.t_dose_ms} ms")
        assert abs(got / TARGET - 1.0) <= GOAL_REL, f"true dose {got:.4f} against the target {TARGET}"

    measure(witness, attempt, figures, safety, window=lambda a: shot_window(a[0]))


def test_a_dose_the_aim_cannot_give_within_the_cap_is_rejected(build_dir, lcm_url, tmp_path, config, witness):
    out, traffic, source, _ = run(tmp_path, lcm_url, config, 50.0, max_irradiation_ms=200.0)
    assert out.outcome == "REJECTED", (out.outcome, out.reason)
    assert "shot.dose_target = 50 cannot be reached at shot.aim_c = 55" in out.reason, out.reason
    assert all(p == 0.0 for _, _, src, p, _ in traffic.aom if src == source)


def test_retherm_shot_dose_prints_the_dose_and_its_exit_status_says_reached(
    build_dir, lcm_url, tmp_path, config, witness
):
    cmd = [sys.executable, "-m", "retherm.cli.shot", "--aim-c", str(AIM_C), "--lcm-url", lcm_url]
    bad = subprocess.run([*cmd, "--dose", "-1"], capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and "--dose -1" in bad.stderr, bad.stderr

    def attempt(i):
        with ProcessGroup(tmp_path / f"a{i}") as group:
            group.start_engine(config, lcm_url)
            group.start_plant(TAU_MS, KAPPA, lcm_url)
            EngineClient(lcm_url).wait_for_status(5.0)
            time.sleep(0.15)
            t0 = time.monotonic()
            r = subprocess.run(
                [*cmd, "--dose", str(TARGET), "--max-irradiation-ms", "800"], capture_output=True, text=True, timeout=30
            )
            return r, t0, time.monotonic()

    def safety(a):
        r = a[0]
        assert r.returncode in (0, 1), r.stdout + r.stderr
        if r.returncode == 1:  # only a host stall's fault may stop it
            assert "FAULT (oa_timeout" in r.stdout or "FAULT (deadline" in r.stdout, r.stdout + r.stderr

    def figures(a):
        r = a[0]
        assert r.returncode == 0, r.stdout
        assert "dose         Omega" in r.stdout and "reached at" in r.stdout, r.stdout

    measure(witness, attempt, figures, safety, window=lambda a: (a[1], a[2]))
