"""A campaign over LCM: the real engine and plant processes, recorded by lcm-logger.

The configs are interleaved site by site: for each site, every config in turn
(in an order that rotates from one site to the next) gets its own engine
and a fresh plant (a site at the start temperature, its probe seeded per
site) and treats every aim, after the previous shot's heat has decayed (8
tau). A burst of host stalls (this VM has them for a minute at a time,
docs/performance.md) then falls on every config alike instead of on
whichever ran during it: run one after the other, one config met 44 of 144
attempts stopped by host stalls and another 2 of 102 in the same campaign,
with nothing in the code to tell them apart (issue 16). Between shots the
engine's state is checked (alive, IDLE or DONE, nothing latched); a shot
that a host stall stopped (the probe silent beyond the OA timeout, or the
loop late: the engine rightly turned the laser off) is repeated after a
RESET, and each repetition counted. Each config's engines report how often
the host stalled them (their "stall at" lines), so that a config's repeats
can be read against the host's behaviour while it ran.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

from retherm import _core
from retherm.aom_command_t import aom_command_t
from retherm.campaign.figures import trace_figures
from retherm.campaign.progress import ProgressPublisher
from retherm.campaign.shot import CampaignError, CampaignShot
from retherm.campaign.sites import Site
from retherm.campaign.true_dose import true_dose_of_plant_truth
from retherm.processes import ProcessGroup, wait_until
from retherm.transport import EngineClient, TransportError, shot_with_repeats, status_dict

COOL_TAUS = 8.0  # the heat of a shot decays to e^-8 = 0.03 % before the next
LOGGER_START_S = 10.0  # at most this long for lcm-logger to record its first events before a site's shots
# The engine's exit report: one line per host stall it saw (a wake-up over 0.5 ms late or a missed period).
_STALL_LINE = re.compile(r"^retherm-engine: stall at \d+ us \(CLOCK_MONOTONIC\): wake-up (\d+) us late", re.M)


@dataclass(frozen=True)
class LcmConfig:
    """One config of a campaign over LCM: its file, its label, its power limit."""

    path: Path
    label: str
    power_max_mw: float


def log_files(out_dir: Path, label: str) -> list[Path]:
    """The lcm-logger files of config `label` in a campaign directory: ``lcm/<label>/<site>.lcmlog``
    (one per site, in the order treated), or the single ``lcm/<label>.lcmlog`` of campaigns written
    before the configs were interleaved."""
    single = Path(out_dir) / "lcm" / f"{label}.lcmlog"
    if single.exists():
        return [single]
    return sorted((Path(out_dir) / "lcm" / label).glob("*.lcmlog"), key=lambda p: p.stat().st_mtime)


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


def _order(configs: list[LcmConfig], site_number: int) -> list[LcmConfig]:
    """The configs for the `site_number`-th site: rotated by one per site."""
    k = site_number % len(configs)
    return configs[k:] + configs[:k]


def run_lcm(
    configs: list[LcmConfig],
    jobs: list[tuple[int, Site, list[float], int]],
    noise_c: float,
    duration_ms: float,
    start_c: float,
    url: str,
    out_dir: Path,
    client: EngineClient,
    attempts: int = 6,
    progress=None,
    announce: ProgressPublisher | None = None,
    into: list[CampaignShot] | None = None,
    on_config=None,
    plant_extra: list | None = None,
    dose_target: float = 0.0,
) -> tuple[list[CampaignShot], dict]:
    """Treat every (site index, site, aims, plant seed) of `jobs` with every config, interleaved.

    For each site, each config in turn (the order rotating from site to site)
    gets its own engine, its own plant and its own lcm-logger recording
    (``out_dir/lcm/<label>/<site>.lcmlog``); the processes' output goes to
    ``out_dir/logs/<label>/``. `progress` is called with 1 per shot treated,
    `on_config` (if given) with the label of the config about to run, `plant_extra` given to every
    plant (its options, e.g. ``--actuation-delay-us``),
    `announce` (if given) told of each shot's start and end on the transport, `dose_target` each shot's thermal
    dose target (0: fixed-time shots).
    Each shot is appended to `into` (default a new list) as soon as its result
    is in, so that a CampaignError or KeyboardInterrupt later leaves every
    shot the engine treated there (a shot a host stall stopped and that was to
    be repeated is kept as it ended). Returns the shots and, per label, a
    summary of its engines' loops (their last status, summed or the worst
    over the sites) and of the host stalls they saw.
    """
    shots: list[CampaignShot] = [] if into is None else into
    shot_id = int(time.time()) % 100000 * 10000
    segments: dict[str, list[dict]] = {c.label: [] for c in configs}
    for number, (index, site, aims, seed) in enumerate(jobs):
        for cfg in _order(configs, number):
            if on_config:
                on_config(cfg.label)
            log = Path(out_dir) / "lcm" / cfg.label / f"{site.name}.lcmlog"
            log.parent.mkdir(parents=True, exist_ok=True)
            with ProcessGroup(Path(out_dir) / "logs" / cfg.label) as group:
                _start_site(group, client, cfg, site, seed, noise_c, start_c, url, log, plant_extra)
                shot_id = _treat_site(
                    cfg,
                    index,
                    site,
                    aims,
                    seed,
                    duration_ms,
                    start_c,
                    client,
                    group,
                    attempts,
                    shot_id,
                    shots,
                    progress,
                    announce,
                    dose_target,
                )
                status = client.wait_for_status(2.0)
                segments[cfg.label].append(_segment(status, log))
    return shots, {label: _summary(segs, Path(out_dir) / "logs" / label) for label, segs in segments.items()}


def _start_site(group, client, cfg, site, seed, noise_c, start_c, url, log: Path, plant_extra) -> None:
    """lcm-logger recording into `log`, the config's engine and the site's plant, up and recording."""
    group.start_logger(log, url)
    group.start_engine(cfg.path, url)
    client.status = None
    client.wait_for_status(5.0)
    group.start_plant(
        site.tau_ms,
        site.kappa_c_per_mw,
        url,
        noise_c=noise_c,
        seed=seed,
        room_c=start_c,
        extra=["--publish-truth", *(plant_extra or [])],  # the true temperature: each shot's true dose
        name=f"plant_{site.name}",
    )
    client.spin(0.3)  # the probe is firing; the engine has measured the loop's dead time
    # On a loaded host lcm-logger could start recording after the first shot (a TSan campaign's log lacked a
    # result). Its file grows once it records (it flushes every 100 ms): the shots wait for that.
    if not wait_until(lambda: log.exists() and log.stat().st_size > 0, LOGGER_START_S):
        raise CampaignError(f"{cfg.label}: lcm-logger recorded nothing in {LOGGER_START_S:g} s: {log}")


def _treat_site(
    cfg,
    index,
    site,
    aims,
    seed,
    duration_ms,
    start_c,
    client,
    group,
    attempts,
    shot_id,
    shots,
    progress,
    announce,
    dose_target=0.0,
) -> int:
    """Every aim of one site with one config's engine; returns the last shot id used. Each shot's true dose
    is that of the plant's truth over its last attempt (true_dose.true_dose_of_plant_truth)."""
    cool_s = COOL_TAUS * site.tau_ms * 1e-3
    dose_cfg = _core.LoadEngineConfigFile(str(cfg.path)).dose

    def before():
        _ready(client, group)
        client.truth_reset()  # the truth of this attempt only

    for aim in aims:
        if announce:
            announce.starting(cfg.label, index, site.name, aim)
        results = []  # a host stall's attempts, then the shot's: its heat decays, RESET, again
        try:
            shot_with_repeats(
                client,
                aim,
                duration_ms,
                shot_id + 1,
                attempts,
                cool_s=cool_s,
                before=before,
                results=results,
                start_temperature_c=start_c,
                timeout_s=5.0,
                dose_target=dose_target,
            )
        except TransportError as exc:
            raise CampaignError(f"{cfg.label}: shot {shot_id + len(results) + 1} at {site.name}: {exc}") from exc
        finally:  # the last result in, whatever stops the campaign now
            shot_id += len(results)
            if results:
                res, stalls = results[-1], [r.reason for r in results[:-1]]
                shots.append(_shot(cfg.label, index, site, aim, start_c, seed, res, cfg.power_max_mw, stalls))
        if progress:
            progress(1)
        if announce:
            announce.shot_done(res.outcome, len(stalls) + 1)
        client.spin(cool_s)  # the laser-off's truth reports are in by now
        shots[-1].true_dose = true_dose_of_plant_truth(dose_cfg, start_c, client.truth_rows)
        if res.outcome == "FAULT":
            client.reset()
    return shot_id


def _segment(status, log: Path) -> dict:
    """One engine's loop, as its last status gives it."""
    d = status_dict(status)
    keys = ("cycles", "latency_p50_us", "latency_p99_us", "latency_max_us", "missed_periods", "realtime")
    keys += ("oa_samples", "oa_lost", "dead_time_mean_us", "dead_time_p99_us")
    return {**{k: d[k] for k in keys}, "log": str(log)}


def _summary(segs: list[dict], log_dir: Path) -> dict:
    """A config's engines together: counts summed, latencies and dead times the worst of its sites, and
    the host stalls its engines reported when they stopped."""
    if not segs:
        return {}
    text = (log_dir / "engine.log").read_text(errors="replace") if (log_dir / "engine.log").exists() else ""
    late = [int(v) for v in _STALL_LINE.findall(text)]
    # Per engine (one per site, each run's output begins with ProcessGroup's "--- date: argv" line): a burst
    # of host stalls shows as one engine with hundreds (the engine reports 256 at most) and the rest with 1-2.
    per_engine = [len(_STALL_LINE.findall(part)) for part in re.split(r"(?m)^--- ", text)[1:]]
    return {
        "engines": len(segs),
        "cycles": sum(s["cycles"] for s in segs),
        "latency_p50_us": sorted(s["latency_p50_us"] for s in segs)[len(segs) // 2],
        "latency_p99_us": max(s["latency_p99_us"] for s in segs),
        "latency_max_us": max(s["latency_max_us"] for s in segs),
        "missed_periods": sum(s["missed_periods"] for s in segs),
        "realtime": all(s["realtime"] for s in segs),
        "oa_samples": sum(s["oa_samples"] for s in segs),
        "oa_lost": sum(s["oa_lost"] for s in segs),
        "dead_time_mean_us": sorted(s["dead_time_mean_us"] for s in segs)[len(segs) // 2],
        "dead_time_p99_us": max(s["dead_time_p99_us"] for s in segs),
        "host_stalls": len(late),
        "host_stalls_over_1ms": sum(1 for v in late if v > 1000),
        "host_stall_max_us": max(late) if late else 0,
        "host_stalls_per_engine": per_engine,
        "logs": sorted({str(Path(s["log"]).parent) for s in segs}),
    }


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
        dose=res.dose,
        dose_target=res.dose_target,
        dose_reached=res.dose_reached,
        t_dose_ms=res.t_dose_ms,
    )


def expected_duration_s(jobs, duration_ms: float, n_configs: int = 1) -> float:
    """Rough wall time of run_lcm (shots, cooling, engine and plant starts), for a progress estimate."""
    per_config = sum(
        1.0 + len(aims) * (duration_ms * 1e-3 + 0.05 + COOL_TAUS * site.tau_ms * 1e-3) for _, site, aims, _ in jobs
    )
    return n_configs * per_config + 1.0
