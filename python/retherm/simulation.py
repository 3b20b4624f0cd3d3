"""Simulated shots through exactly the engine's C++ code (``retherm._core``).

Far faster than real time and deterministic: a 200 ms shot takes ~30 us.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retherm import _core, paper
from retherm.metrics import ShotMetrics, shot_metrics

# The simulated cases of the paper's Fig. 8 (Sec. 4): (tau_ms, kappa, aim_c).
PAPER_CASES = paper.FIG8_SITES


@dataclass
class SimulatedShot:
    """One simulated shot: traces at the 1 kHz control instants and metrics."""

    t_ms: np.ndarray
    true_temperature_c: np.ndarray
    measured_temperature_c: np.ndarray
    power_mw: np.ndarray
    state: np.ndarray
    engine_metrics: object  # _core.ShotMetrics: on the measured temperature, as the engine reports
    true_metrics: ShotMetrics  # on the true site temperature
    fault: object
    reason: str
    controller_used: object = None  # _core.ControllerUsed: which control law ran the shot
    controller_reason: str = ""  # why it ran, or why the model-based controller fell back
    true_peak_c: float = float("nan")  # the site's exact highest temperature during the loop (between samples too)


def simulate_shot(
    config=None,
    tau_ms: float = 22.0,
    kappa_c_per_mw: float = 0.837,
    aim_c: float = 30.0,
    duration_ms: float = 200.0,
    noise_c: float = 0.0,
    energy_jitter_rel: float = 0.0,
    seed: int = 1,
    room_c: float = 20.0,
    options=None,
) -> SimulatedShot:
    """Simulate one shot on a first-order site (see ``_core.SimulateShot``).

    Parameters
    ----------
    config : _core.EngineConfig, optional
        Controller config; the paper's by default.
    tau_ms, kappa_c_per_mw : float
        The site: time constant in ms and static gain in degC/mW.
    aim_c : float
        Aim temperature, degC.
    duration_ms : float
        Closed-loop time after the 3 ms calibration.
    noise_c, energy_jitter_rel, seed : float, float, int
        OA measurement noise (degC equivalent), pulse-energy jitter, seed.
    """
    cfg = config if config is not None else _core.EngineConfig.Paper()
    probe = _core.OaProbeParams()
    probe.grueneisen = cfg.calibration.grueneisen
    probe.noise_c = noise_c
    probe.energy_jitter_rel = energy_jitter_rel
    probe.seed = seed
    site = _core.ThermalSiteParams(tau_ms, kappa_c_per_mw, room_c)
    req = _core.ShotRequest(1, aim_c, duration_ms, 0.0, room_c)
    r = _core.SimulateShot(cfg, site, probe, req, options or _core.ShotSimulationOptions())
    t = np.asarray(r.t_ms)
    ctl = np.asarray(r.state) == int(_core.EngineState.kControlling)
    if ctl.any():
        truth = shot_metrics(t[ctl], np.asarray(r.true_temperature_c)[ctl], aim_c)
    else:  # the shot faulted before the loop started (e.g. calibration): no metrics
        nan = float("nan")
        truth = ShotMetrics(nan, nan, nan, nan, nan)
    return SimulatedShot(
        t_ms=t,
        true_temperature_c=np.asarray(r.true_temperature_c),
        measured_temperature_c=np.asarray(r.measured_temperature_c),
        power_mw=np.asarray(r.power_mw),
        state=np.asarray(r.state),
        engine_metrics=r.record.metrics,
        true_metrics=truth,
        fault=r.record.fault,
        reason=r.record.reason,
        controller_used=r.record.controller_used,
        controller_reason=r.record.controller_reason,
        true_peak_c=r.true_peak_c,
    )
