"""A campaign through the bindings: exactly the engine's code, simulated time, all cores.

Each shot is ``_core.SimulateShot`` on a first-order site with the probe's
noise, one engine per shot as a real one; shots are spread over worker
processes in chunks (the bindings hold the GIL within a shot).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from retherm import _core
from retherm.campaign.figures import trace_figures
from retherm.campaign.shot import CampaignError, CampaignShot
from retherm.campaign.sites import Site
from retherm.campaign.true_dose import true_dose_at_laser_off
from retherm.transport import CONTROLLER_NAMES, FAULT_NAMES


def _options(actuation_delay_us: float, actuation_jitter_us: float, seed: int):
    """The loop's timing of a simulated shot: the bridge's delay and jitter (0: lock-step), seeded per shot."""
    o = _core.ShotSimulationOptions()
    o.actuation_delay_us, o.actuation_jitter_us, o.timing_seed = actuation_delay_us, actuation_jitter_us, seed
    return o


def _one(
    cfg,
    probe,
    label: str,
    index: int,
    site: Site,
    aim_c: float,
    seed: int,
    duration_ms: float,
    start_c: float,
    timing: tuple[float, float] = (0.0, 0.0),
    dose_target: float = 0.0,
) -> CampaignShot:
    probe.seed = seed
    req = _core.ShotRequest(1, aim_c, duration_ms, 0.0, start_c, dose_target)
    site_params = _core.ThermalSiteParams(site.tau_ms, site.kappa_c_per_mw, start_c)
    r = _core.SimulateShot(cfg, site_params, probe, req, _options(*timing, seed))
    trace = {
        "t_ms": np.asarray(r.t_ms, dtype=np.float32),
        "temperature_c": np.asarray(r.measured_temperature_c, dtype=np.float32),
        "power_mw": np.asarray(r.power_mw, dtype=np.float32),
        "state": np.asarray(r.state, dtype=np.int8),
    }
    true_c = np.asarray(r.true_temperature_c, dtype=np.float32)
    fault = int(r.record.fault)
    limit = cfg.limits.power_max_mw
    fig = trace_figures(trace, aim_c, start_c, site.tau_ms, site.kappa_c_per_mw, limit)
    true_fig = trace_figures(trace, aim_c, start_c, site.tau_ms, site.kappa_c_per_mw, limit, temperature_c=true_c)
    rec = r.record
    return CampaignShot(
        dose=rec.dose,
        true_dose=true_dose_at_laser_off(cfg, trace, true_c, start_c),
        dose_target=dose_target,
        dose_reached=bool(rec.dose_reached),
        t_dose_ms=rec.t_dose_ms,
        config=label,
        site_index=index,
        site=site,
        aim_c=aim_c,
        start_c=start_c,
        seed=seed,
        outcome="DONE" if fault == 0 else "FAULT",
        fault=FAULT_NAMES.get(fault, str(fault)),
        reason=r.record.reason,
        controller=CONTROLLER_NAMES.get(int(r.record.controller_used), str(r.record.controller_used)),
        figures=fig,
        true_figures=true_fig,
        trace=trace,
        true_temperature_c=true_c,
    )


def _chunk(args, out: list[CampaignShot] | None = None) -> list[CampaignShot]:
    """The shots of one chunk, each appended to `out` (default a new list) as it is simulated.

    A shot the engine's code refuses raises a CampaignError; in a worker process (no `out`) the shots of
    the chunk simulated before it travel back with the error, as its ``shots``.
    """
    toml_text, label, jobs, noise_c, duration_ms, start_c, timing, dose_target = args
    own = out is None
    out = [] if own else out
    cfg = _core.ParseEngineConfig(toml_text, label)
    probe = _core.OaProbeParams()
    probe.grueneisen = cfg.calibration.grueneisen
    probe.noise_c = noise_c
    for i, site, aim, seed in jobs:
        try:
            out.append(_one(cfg, probe, label, i, site, aim, seed, duration_ms, start_c, timing, dose_target))
        except (ValueError, RuntimeError) as exc:
            err = CampaignError(f"{label}: the simulated shot at site {site.name} at {aim:g} degC failed: {exc}")
            err.shots = out if own else []
            raise err from None
    return out


def run_sim(
    toml_text: str,
    label: str,
    jobs: list[tuple[int, Site, float, int]],
    noise_c: float,
    duration_ms: float,
    start_c: float,
    workers: int | None = None,
    progress=None,
    into: list[CampaignShot] | None = None,
    actuation_delay_us: float = 0.0,
    actuation_jitter_us: float = 0.0,
    dose_target: float = 0.0,
) -> list[CampaignShot]:
    """Simulate `jobs` (site index, site, aim, probe seed) with the config `toml_text`.

    actuation_delay_us, actuation_jitter_us: the laser bridge's delay (and a jitter uniform on [0, it])
    from the engine's step to the command taking effect (ShotSimulationOptions; 0: lock-step).

    dose_target: each shot's thermal dose target (shot_request_t.dose_target; 0: fixed-time shots).

    workers: processes (default: every CPU; 1 runs in this process).
    progress: called with the number of shots finished since the last call.
    into: the list the shots are appended to as they finish (default a new
    one; returned): a CampaignError (a shot failed) or KeyboardInterrupt leaves
    every shot simulated before it there, those of chunks that other workers
    finished as well (then not in the order of `jobs`).
    """
    out: list[CampaignShot] = [] if into is None else into
    timing = (float(actuation_delay_us), float(actuation_jitter_us))
    workers = workers or os.cpu_count() or 1
    if workers == 1 or len(jobs) < 200:
        step = max(1, len(jobs) // 50)
        for k in range(0, len(jobs), step):
            _chunk((toml_text, label, jobs[k : k + step], noise_c, duration_ms, start_c, timing, dose_target), out)
            if progress:
                progress(len(jobs[k : k + step]))
        return out
    size = max(50, math.ceil(len(jobs) / (workers * 8)))
    chunks = [
        (toml_text, label, jobs[k : k + size], noise_c, duration_ms, start_c, timing, dose_target)
        for k in range(0, len(jobs), size)
    ]
    futures = []
    taken = 0
    try:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_chunk, c) for c in chunks]
            try:
                for fut in futures:
                    part = fut.result()
                    out += part
                    taken += 1
                    if progress:
                        progress(len(part))
            except BaseException:
                for fut in futures:
                    fut.cancel()  # those not started; the running ones finish as the pool shuts down
                raise
    except BrokenProcessPool as exc:
        raise CampaignError(f"{label}: a simulation worker process died ({exc})") from None
    finally:  # a chunk failed or the run was interrupted: what the workers finished is kept
        for fut in futures[taken:]:
            if fut.done() and not fut.cancelled():
                exc = fut.exception()
                out += fut.result() if exc is None else getattr(exc, "shots", [])
    return out
