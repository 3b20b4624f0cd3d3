"""A campaign over LCM: the real engine and plant processes, recorded by lcm-logger.

One engine per config; the plant is restarted for each site (a fresh site at
the start temperature, its probe seeded per site); every aim is treated on it
after the previous shot's heat has decayed (8 tau). Between shots the
engine's state is checked (alive, IDLE or DONE, nothing latched); a shot that
a host stall stopped (the probe silent beyond the OA timeout, or the loop
late: the engine rightly turned the laser off) is repeated after a RESET, and
each repetition counted.
"""

from __future__ import annotations

import time
from pathlib import Path

from retherm.aom_command_t import aom_command_t
from retherm.campaign.figures import trace_figures
from retherm.campaign.progress import ProgressPublisher
from retherm.campaign.shot import CampaignError, CampaignShot
from retherm.campaign.sites import Site
from retherm.processes import ProcessGroup
from retherm.transport import EngineClient, TransportError

# Faults a host stall of a VM without a real-time kernel causes on a healthy shot.
HOST_STALL_FAULTS = ("oa_timeout", "deadline")
COOL_TAUS = 8.0  # the heat of a shot decays to e^-8 = 0.03 % before the next


def _ready(client: EngineClient, group: ProcessGroup, timeout_s: float = 2.0) -> None:
    """The engine is alive and IDLE or DONE with nothing latched (a latched fault is reset)."""
    dead = [c.name for c in group.dead()]
    if dead:
        raise CampaignError(f"{', '.join(dead)} exited during the campaign (see its log in {group.log_dir})")
    status = client.wait_for_status(timeout_s)
    if status.state == aom_command_t.STATE_FAULT:
        client.reset()
        client.spin(0.05)
        status = client.wait_for_status(timeout_s)
    if status.state not in (aom_command_t.STATE_IDLE, aom_command_t.STATE_DONE):
        raise CampaignError(f"the engine is in state {status.state} between shots ({status.fault_reason!r})")


def run_lcm(
    config_path: Path,
    label: str,
    jobs: list[tuple[int, Site, list[float], int]],
    noise_c: float,
    duration_ms: float,
    start_c: float,
    power_max_mw: float,
    url: str,
    out_dir: Path,
    client: EngineClient,
    attempts: int = 6,
    progress=None,
    announce: ProgressPublisher | None = None,
    into: list[CampaignShot] | None = None,
) -> tuple[list[CampaignShot], dict]:
    """Treat every (site index, site, aims, plant seed) of `jobs` with the engine on `config_path`.

    The traffic is recorded to ``out_dir/lcm/<label>.lcmlog``, the processes'
    output to ``out_dir/logs/<label>/``; `progress` is called with 1 per shot
    treated, `announce` (if given) told of each shot's start and end on the
    transport. Each shot is appended to `into` (default a new list) as soon as
    its result is in, so that a CampaignError or KeyboardInterrupt later leaves
    every shot the engine treated there (a shot a host stall stopped and that
    was to be repeated is kept as it ended). Returns the shots and a summary
    of the engine's loop (its last status).
    """
    log_path = out_dir / "lcm" / f"{label}.lcmlog"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    shots: list[CampaignShot] = [] if into is None else into
    shot_id = int(time.time()) % 100000 * 10000
    with ProcessGroup(out_dir / "logs" / label) as group:
        group.start_logger(log_path, url)
        group.start_engine(config_path, url)
        client.status = None
        client.wait_for_status(5.0)
        for index, site, aims, seed in jobs:
            plant = group.start_plant(
                site.tau_ms,
                site.kappa_c_per_mw,
                url,
                noise_c=noise_c,
                seed=seed,
                room_c=start_c,
                name=f"plant_{site.name}",
            )
            client.spin(0.2)  # the probe is firing
            cool_s = COOL_TAUS * site.tau_ms * 1e-3
            for aim in aims:
                if announce:
                    announce.starting(label, index, site.name, aim)
                res, stalls = None, []
                try:
                    for _ in range(attempts):
                        if res is not None:  # the last attempt a host stall stopped: its heat decays, RESET, again
                            client.spin(cool_s)
                            client.reset()
                        _ready(client, group)
                        shot_id += 1
                        try:
                            new = client.shot(
                                aim, duration_ms, shot_id=shot_id, start_temperature_c=start_c, timeout_s=5.0
                            )
                        except TransportError as exc:
                            raise CampaignError(f"{label}: shot {shot_id} at {site.name}: {exc}") from exc
                        if res is not None:
                            stalls.append(res.reason)
                        res = new
                        if not (res.outcome == "FAULT" and res.fault in HOST_STALL_FAULTS):
                            break
                finally:  # the last result in, whatever stops the campaign now
                    if res is not None:
                        shots.append(_shot(label, index, site, aim, start_c, seed, res, power_max_mw, stalls))
                if progress:
                    progress(1)
                if announce:
                    announce.shot_done(res.outcome, len(stalls) + 1)
                client.spin(cool_s)
                if res.outcome == "FAULT":
                    client.reset()
            group.stop(plant)
        status = client.wait_for_status(2.0)
        summary = {
            "cycles": status.cycles,
            "latency_p50_us": status.latency_p50_us,
            "latency_p99_us": status.latency_p99_us,
            "latency_max_us": status.latency_max_us,
            "missed_periods": status.overruns,
            "realtime": bool(status.realtime),
            "oa_samples": status.oa_samples,
            "oa_lost": status.oa_lost,
            "log": str(log_path),
        }
    return shots, summary


def _shot(label, index, site, aim, start_c, seed, res, power_max_mw, stalls) -> CampaignShot:
    tr = res.trace
    fig = trace_figures(tr, aim, start_c, site.tau_ms, site.kappa_c_per_mw, power_max_mw)
    return CampaignShot(
        config=label,
        site_index=index,
        site=site,
        aim_c=aim,
        start_c=start_c,
        seed=seed,
        outcome=res.outcome,
        fault=res.fault,
        reason=res.reason,
        controller=res.controller,
        figures=fig,
        attempts=len(stalls) + 1,
        stall_faults=stalls,
        shot_id=res.shot_id,
        trace={k: tr[k] for k in ("t_ms", "temperature_c", "power_mw", "state") if k in tr},
    )


def expected_duration_s(jobs, duration_ms: float) -> float:
    """Rough wall time of run_lcm (shots, cooling, plant restarts), for a progress estimate."""
    return (
        sum(
            0.45 + len(aims) * (duration_ms * 1e-3 + 0.05 + COOL_TAUS * site.tau_ms * 1e-3) for _, site, aims, _ in jobs
        )
        + 1.0
    )
