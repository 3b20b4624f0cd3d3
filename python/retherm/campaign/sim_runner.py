"""A campaign through the bindings: exactly the engine's code, simulated time, all cores.

Each shot is ``_core.SimulateShot`` on a first-order site with the probe's
noise, one engine per shot as a real one; shots are spread over worker
processes in chunks (the bindings hold the GIL within a shot).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from retherm import _core
from retherm.campaign.figures import trace_figures
from retherm.campaign.shot import CampaignShot
from retherm.campaign.sites import Site
from retherm.transport import CONTROLLER_NAMES, FAULT_NAMES


def _one(
    cfg, probe, label: str, index: int, site: Site, aim_c: float, seed: int, duration_ms: float, start_c: float
) -> CampaignShot:
    probe.seed = seed
    req = _core.ShotRequest(1, aim_c, duration_ms, 0.0, start_c)
    r = _core.SimulateShot(cfg, _core.ThermalSiteParams(site.tau_ms, site.kappa_c_per_mw, start_c), probe, req)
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
    return CampaignShot(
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


def _chunk(args) -> list[CampaignShot]:
    toml_text, label, jobs, noise_c, duration_ms, start_c = args
    cfg = _core.ParseEngineConfig(toml_text, label)
    probe = _core.OaProbeParams()
    probe.grueneisen = cfg.calibration.grueneisen
    probe.noise_c = noise_c
    return [_one(cfg, probe, label, i, site, aim, seed, duration_ms, start_c) for i, site, aim, seed in jobs]


def run_sim(
    toml_text: str,
    label: str,
    jobs: list[tuple[int, Site, float, int]],
    noise_c: float,
    duration_ms: float,
    start_c: float,
    workers: int | None = None,
    progress=None,
) -> list[CampaignShot]:
    """Simulate `jobs` (site index, site, aim, probe seed) with the config `toml_text`.

    workers: processes (default: every CPU; 1 runs in this process).
    progress: called with the number of shots finished since the last call.
    """
    workers = workers or os.cpu_count() or 1
    if workers == 1 or len(jobs) < 200:
        out = []
        step = max(1, len(jobs) // 50)
        for k in range(0, len(jobs), step):
            out += _chunk((toml_text, label, jobs[k : k + step], noise_c, duration_ms, start_c))
            if progress:
                progress(len(jobs[k : k + step]))
        return out
    size = max(50, math.ceil(len(jobs) / (workers * 8)))
    chunks = [(toml_text, label, jobs[k : k + size], noise_c, duration_ms, start_c) for k in range(0, len(jobs), size)]
    out = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for part in pool.map(_chunk, chunks):
            out += part
            if progress:
                progress(len(part))
    return out
