#!/usr/bin/env python3
"""The engine's loop timing measured against the kernel's own, in one run.

Runs cyclictest (Debian's rt-tests; one thread pinned to each CPU) at the
control thread's priority for the same seconds as the engine and the plant over real LCM (udpm, ttl=0), while
shots of 100 ms are treated on the paper's three sites (noise-free) in turn,
and prints side by side:

- wake-up latency p50 / p99 / p99.9 / max of the engine's control step and of
  cyclictest, and their ratios; periods missed; the host stalls each saw
  (wake-ups later than --stall-us) and how many of the engine's cyclictest saw
  too (within --match-ms);
- the age of the averaged OA samples at the control instant, and the latency
  from the OA sample's publication (and arrival) to the AOM command's
  publication; the age of the command when the plant applies it;
- the shots' rise and overshoot over LCM against the lock-step simulation of
  the same engine code on the same sites, and every shot that did not end
  DONE with whether cyclictest saw a stall during it.

Prints the figures and writes them as JSON to --out; asserts nothing (exit 0
when it measured, 1 when a process failed, 2 on bad usage). Example:
    .venv/bin/python benchmarks/bench_loop_timing.py --seconds 30
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from retherm import _core
from retherm.processes import REPO, ProcessGroup
from retherm.simulation import PAPER_CASES, simulate_shot
from retherm.transport import EngineClient
from tqdm import tqdm

NUM = r"(-?[\d.]+)"
ENGINE_STOP = re.compile(
    rf"stopped after (\d+) cycles; wake-up latency p50 {NUM} us, p99 {NUM} us, p99.9 {NUM} us, max {NUM} us,"
    rf" (\d+) missed periods; OA samples (\d+) \(lost (\d+), queue overflow (\d+)\); OA one-way LCM latency"
    rf" p50 {NUM} us, p99 {NUM} us, max {NUM} us"
)
ENGINE_TICK = re.compile(
    rf"tick (\w+): (\d+) steps on the last OA pulse of their millisecond, (\d+) on a lost pulse, (\d+) on the"
    rf" backstop clock; sample age at the control instant mean {NUM} us, p50 {NUM} us, p99 {NUM} us, max {NUM}"
    rf" us; OA publication -> AOM publication p50 {NUM} us, p99 {NUM} us, max {NUM} us; OA arrival -> AOM"
    rf" publication p50 {NUM} us, p99 {NUM} us, max {NUM} us"
)
ENGINE_STALL = re.compile(r"stall at (\d+) us \(CLOCK_MONOTONIC\): wake-up (\d+) us late, (\d+) periods missed")
PLANT_AGE = re.compile(
    rf"AOM command age when applied \(engine publication -> laser\) p50 {NUM} us, p99 {NUM} us,"
    rf" max {NUM} us"
)
SPIKE = re.compile(r"Spike:\s+(\d+):\s+TS:\s+(\d+)")


@dataclass
class Histogram:
    """A latency histogram in 1 us bins (cyclictest's) with its exact maximum."""

    counts: list[int]
    max_us: float
    overflows: int = 0

    def quantile(self, q: float) -> float:
        total = sum(self.counts) + self.overflows
        target = int(q * (total - 1))
        seen = 0
        for us, n in enumerate(self.counts):
            seen += n
            if seen > target:
                return float(us)
        return float(len(self.counts))


@dataclass
class ShotRow:
    site: tuple
    outcome: str
    fault: str
    reason: str
    t_rise_ms: float
    overshoot_pct: float
    end_us: int
    duration_ms: float
    timing: dict = field(default_factory=dict)


def lockstep_with_dead_time(config, tau_ms: float, kappa: float, aim_c: float, duration_ms: float, dead_us: float):
    """The lock-step simulation (as ``SimulateShot``, noise-free) with the
    command applied `dead_us` after the step instead of at once: how much of
    the difference over LCM the transport's dead time explains. With
    ``dead_us = 0`` it is exactly the lock-step simulation."""
    eng = _core.Engine(config)
    site = _core.ThermalSite(_core.ThermalSiteParams(tau_ms, kappa, config.calibration.start_temperature_c))
    gamma = config.calibration.grueneisen
    req = _core.ShotRequest()
    req.shot_id, req.aim_c, req.duration_ms = 1, aim_c, duration_ms
    if not eng.StartShot(req, 0):
        raise RuntimeError("the engine refused the shot")
    h = config.ts_s / 3
    d = min(max(dead_us * 1e-6, 0.0), h)
    u_old = u_new = 0.0
    seq, n = 0, 0
    while True:
        n += 1
        for m in range(3):
            if m == 0:  # the previous command until the new one arrives
                site.Advance(u_old, d)
                site.Advance(u_new, h - d)
            else:
                site.Advance(u_new, h)
            s = _core.OaSample()
            s.seq, s.amplitude, s.pulse_energy_uj = seq, gamma.Gamma(site.temperature_c()), 1.0
            s.receipt_us = int(round(((n - 1) + (m + 1) / 3) * config.ts_s * 1e6))
            eng.PushOaSample(s)
            seq += 1
        out = eng.Step(int(round(n * config.ts_s * 1e6)))
        u_old, u_new = u_new, out.power_mw
        if out.shot_ended:
            return eng.record().metrics


def parse_histfile(path: Path) -> Histogram:
    """cyclictest's histogram file: one column per measuring thread, summed."""
    counts, max_us, overflows = [], 0.0, 0
    for line in path.read_text().splitlines():
        if line.startswith("# Max Latencies:"):
            max_us = max(float(x) for x in line.split(":")[1].split())
        elif line.startswith("# Histogram Overflows:"):
            overflows = sum(int(x) for x in line.split(":")[1].split())
        elif line and not line.startswith("#"):
            counts.append(sum(int(x) for x in line.split()[1:]))
    return Histogram(counts, max_us, overflows)


def run(args) -> dict:
    logs = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="retherm-loop-"))
    logs.mkdir(parents=True, exist_ok=True)
    hist = logs / "cyclictest.hist"
    shots: list[ShotRow] = []
    t_start = time.monotonic()
    with ProcessGroup(logs) as group:
        ct = subprocess.Popen(
            # One measuring thread pinned to each CPU: a stall of either core is seen.
            [
                args.cyclictest,
                "-m",
                "-p",
                str(args.priority),
                "-i",
                "1000",
                "-a",
                "-t",
                "-q",
                "-D",
                f"{int(args.seconds)}",
                "-h",
                "20000",
                f"--histfile={hist}",
                f"--spike={int(args.stall_us)}",
                "--spike-nodes=100000",
            ],
            stdout=open(logs / "cyclictest.log", "w"),
            stderr=subprocess.STDOUT,  # noqa: SIM115
            stdin=subprocess.DEVNULL,
        )
        engine = group.start_engine(args.config, args.lcm_url, ["--priority", str(args.priority), "--tick", args.tick])
        client = EngineClient(args.lcm_url)
        client.wait_for_status(5.0)
        bar = tqdm(total=int(args.seconds), desc=f"engine + plant + cyclictest ({args.tick} tick)", unit="s")
        i = 0
        while time.monotonic() - t_start < args.seconds - 2.0:
            tau, kappa, aim = PAPER_CASES[i % len(PAPER_CASES)]
            plant = group.start_plant(tau, kappa, args.lcm_url, name=f"plant{i}")
            time.sleep(0.3)
            for _ in range(args.shots_per_site):
                if time.monotonic() - t_start > args.seconds - 1.5:
                    break
                out = client.shot(aim, args.duration_ms)
                shots.append(
                    ShotRow(
                        (tau, kappa, aim),
                        out.outcome,
                        out.fault,
                        out.reason,
                        out.t_rise_ms,
                        out.overshoot_pct,
                        out.utime,
                        args.duration_ms,
                        out.timing,
                    )
                )
                client.reset()
                time.sleep(max(0.3, 8 * tau * 1e-3))  # cool down to room temperature
                bar.n = min(int(time.monotonic() - t_start), int(args.seconds))
                bar.refresh()
            group.stop(plant)
            i += 1
        while ct.poll() is None and time.monotonic() - t_start < args.seconds + 10:
            time.sleep(0.2)
            bar.n = min(int(time.monotonic() - t_start), int(args.seconds))
            bar.refresh()
        bar.close()
        if ct.poll() is None:
            ct.kill()
        group.stop(engine)
    return collect(args, logs, hist, shots)


def collect(args, logs: Path, hist_path: Path, shots: list[ShotRow]) -> dict:
    text = (logs / "engine.log").read_text()
    stop = ENGINE_STOP.findall(text)
    tick = ENGINE_TICK.findall(text)
    if not stop or not tick or not hist_path.exists():
        raise RuntimeError(f"a process did not report: see {logs}")
    s = [float(x) for x in stop[-1]]
    t = tick[-1]
    ct_hist = parse_histfile(hist_path)
    spikes = [(int(ts), int(lat)) for lat, ts in SPIKE.findall((logs / "cyclictest.log").read_text())]
    stalls = [(int(a), int(b), int(c)) for a, b, c in ENGINE_STALL.findall(text.split("--- ")[-1])]
    match_us = args.match_ms * 1000
    seen_by_both = sum(1 for at, _, _ in stalls if any(abs(at - ts) <= match_us for ts, _ in spikes))
    plant_ages = [
        [float(x) for x in m] for p in sorted(logs.glob("plant*.log")) for m in PLANT_AGE.findall(p.read_text())
    ]

    engine = {"p50": s[1], "p99": s[2], "p99.9": s[3], "max": s[4]}
    kernel = {
        "p50": ct_hist.quantile(0.5),
        "p99": ct_hist.quantile(0.99),
        "p99.9": ct_hist.quantile(0.999),
        "max": ct_hist.max_us,
    }
    sites = []
    plant_p50 = median_of(plant_ages, 0) if plant_ages else 0.0
    config = _core.LoadEngineConfigFile(str(args.config))
    for site in PAPER_CASES:
        rows = [r for r in shots if r.site == site and r.outcome == "DONE"]
        sim = simulate_shot(config, *site, duration_ms=args.duration_ms).engine_metrics
        d_rise = [r.t_rise_ms - sim.t_rise_ms for r in rows]
        d_m = [r.overshoot_pct - sim.overshoot_pct for r in rows]
        # The dead time of each shot: its pulse-to-command latency (p50) plus
        # the command's age at the plant (p50 of the run).
        dead = [r.timing.get("sample_to_command_p50_us", 0.0) + plant_p50 for r in rows]
        dt_rise, dt_m = [], []
        for r, dead_us in zip(rows, dead):
            m = lockstep_with_dead_time(config, *site, args.duration_ms, dead_us)
            dt_rise.append(r.t_rise_ms - m.t_rise_ms)
            dt_m.append(r.overshoot_pct - m.overshoot_pct)
        sites.append(
            {
                "tau_ms": site[0],
                "kappa": site[1],
                "aim_c": site[2],
                "shots": len(rows),
                "sim_rise_ms": sim.t_rise_ms,
                "sim_overshoot_pct": sim.overshoot_pct,
                "rise_ms": [r.t_rise_ms for r in rows],
                "overshoot_pct": [r.overshoot_pct for r in rows],
                "max_abs_d_rise_ms": max((abs(x) for x in d_rise), default=float("nan")),
                "max_abs_d_overshoot_pts": max((abs(x) for x in d_m), default=float("nan")),
                "mean_d_rise_ms": statistics.mean(d_rise) if d_rise else float("nan"),
                "mean_d_overshoot_pts": statistics.mean(d_m) if d_m else float("nan"),
                "dead_time_us_mean": statistics.mean(dead) if dead else float("nan"),
                "max_abs_d_rise_vs_dead_time_ms": max((abs(x) for x in dt_rise), default=float("nan")),
                "max_abs_d_overshoot_vs_dead_time_pts": max((abs(x) for x in dt_m), default=float("nan")),
                "steps_on_clock": sum(r.timing.get("steps_on_clock", 0) for r in rows),
                "steps_on_lost_pulse": sum(r.timing.get("steps_on_lost_pulse", 0) for r in rows),
            }
        )
    faulted = []
    for r in shots:
        if r.outcome == "DONE":
            continue
        lo, hi = r.end_us - (r.duration_ms + 20) * 1000, r.end_us + 20000
        faulted.append(
            {
                "site": r.site,
                "outcome": r.outcome,
                "fault": r.fault,
                "reason": r.reason,
                "cyclictest_stall": any(lo <= ts <= hi for ts, _ in spikes),
            }
        )
    return {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "machine": {
            "cores": os.cpu_count(),
            "kernel": platform.release(),
            "cpu": cpu_model(),
            "load_1min_end": os.getloadavg()[0],
        },
        "seconds": args.seconds,
        "tick": t[0],
        "priority": args.priority,
        "stall_us": args.stall_us,
        "wakeup_us": {
            "engine": engine,
            "cyclictest": kernel,
            "ratio": {k: (engine[k] / kernel[k] if kernel[k] else float("nan")) for k in engine},
        },
        "cycles": {
            "engine": int(s[0]),
            "cyclictest": sum(ct_hist.counts) + ct_hist.overflows,
            "cyclictest_threads": os.cpu_count(),
        },
        "missed_periods": int(s[5]),
        "stalls": {"engine": len(stalls), "cyclictest": len(spikes), "engine_seen_by_cyclictest": seen_by_both},
        "oa": {
            "samples": int(s[6]),
            "lost": int(s[7]),
            "overflow": int(s[8]),
            "one_way_p50_us": s[9],
            "one_way_p99_us": s[10],
            "one_way_max_us": s[11],
        },
        "steps": {"on_sample": int(t[1]), "on_lost_pulse": int(t[2]), "on_clock": int(t[3])},
        "sample_age_us": {"mean": float(t[4]), "p50": float(t[5]), "p99": float(t[6]), "max": float(t[7])},
        "sample_to_command_us": {"p50": float(t[8]), "p99": float(t[9]), "max": float(t[10])},
        "arrival_to_command_us": {"p50": float(t[11]), "p99": float(t[12]), "max": float(t[13])},
        # One plant per site visit: the median over the plants, and the worst one's p99 and max.
        "plant_command_age_us": {
            "p50": median_of(plant_ages, 0),
            "p99": median_of(plant_ages, 1),
            "p99_worst": max((a[1] for a in plant_ages), default=float("nan")),
            "max": max((a[2] for a in plant_ages), default=float("nan")),
        },
        "shots": {
            "total": len(shots),
            "done": sum(r.outcome == "DONE" for r in shots),
            "sites": sites,
            "not_done": faulted,
        },
        "logs": str(logs),
    }


def median_of(rows: list[list[float]], column: int) -> float:
    return statistics.median([r[column] for r in rows]) if rows else float("nan")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def report(r: dict) -> None:
    w = r["wakeup_us"]
    print(
        f"\nmachine: {r['machine']['cores']} cores, {r['machine']['cpu']}, kernel {r['machine']['kernel']},"
        f" load {r['machine']['load_1min_end']:.2f} (1 min, at the end); {r['seconds']:.0f} s,"
        f" SCHED_FIFO priority {r['priority']}, tick: {r['tick']}"
    )
    print(f"\nwake-up latency, us      {'p50':>7} {'p99':>7} {'p99.9':>7} {'max':>8}")
    for name in ("engine", "cyclictest"):
        v = w[name]
        print(f"  {name:<22} {v['p50']:7.0f} {v['p99']:7.0f} {v['p99.9']:7.0f} {v['max']:8.0f}")
    ra = w["ratio"]
    print(f"  {'ratio engine/kernel':<22} {ra['p50']:7.2f} {ra['p99']:7.2f} {ra['p99.9']:7.2f} {ra['max']:8.2f}")
    st = r["stalls"]
    print(
        f"cycles: engine {r['cycles']['engine']}, cyclictest {r['cycles']['cyclictest']}"
        f" ({r['cycles']['cyclictest_threads']} threads, one per CPU);"
        f" missed periods (engine): {r['missed_periods']}"
    )
    print(
        f"host stalls (wake-up > {r['stall_us']:.0f} us): engine {st['engine']}, cyclictest {st['cyclictest']};"
        f" engine stalls that cyclictest saw too: {st['engine_seen_by_cyclictest']} of {st['engine']}"
    )
    sp, a, s2c, a2c, pa = (
        r["steps"],
        r["sample_age_us"],
        r["sample_to_command_us"],
        r["arrival_to_command_us"],
        r["plant_command_age_us"],
    )
    print(
        f"\nsteps: {sp['on_sample']} on the last OA pulse of their millisecond, {sp['on_lost_pulse']} on a lost"
        f" pulse, {sp['on_clock']} on the backstop clock (also while no plant ran)"
    )
    print(f"  {'us':<44} {'mean':>6} {'p50':>6} {'p99':>6} {'max':>7}")
    print(
        f"  {'age of the averaged samples at the step':<44} {a['mean']:6.0f} {a['p50']:6.0f} {a['p99']:6.0f}"
        f" {a['max']:7.0f}   (lock-step: 333)"
    )
    print(
        f"  {'OA publication -> AOM command publication':<44} {'':>6} {s2c['p50']:6.0f} {s2c['p99']:6.0f}"
        f" {s2c['max']:7.0f}"
    )
    print(
        f"  {'OA arrival -> AOM command publication':<44} {'':>6} {a2c['p50']:6.0f} {a2c['p99']:6.0f} {a2c['max']:7.0f}"
    )
    print(
        f"  {'AOM command age when the plant applies it':<44} {'':>6} {pa['p50']:6.0f} {pa['p99']:6.0f}"
        f" {pa['max']:7.0f}   (median of the plants; worst p99 {pa['p99_worst']:.0f})"
    )
    o = r["oa"]
    print(
        f"OA samples {o['samples']}, lost {o['lost']}, queue overflows {o['overflow']}; one-way LCM latency"
        f" p50 {o['one_way_p50_us']:.0f} us, p99 {o['one_way_p99_us']:.0f} us"
    )
    sh = r["shots"]
    print(
        f"\nshots over LCM vs the lock-step simulation (measured temperature, noise-free): {sh['done']} of"
        f" {sh['total']} DONE"
    )
    print(
        f"  {'tau':>4} {'kappa':>6} {'aim':>4} {'n':>3} | {'sim rise':>8} {'mean d':>7} {'max |d|':>7} |"
        f" {'sim M':>6} {'mean d':>7} {'max |d|':>7} | clock/lost steps | dead time: us, max |d| rise, M"
    )
    for v in sh["sites"]:
        print(
            f"  {v['tau_ms']:4.0f} {v['kappa']:6.3f} {v['aim_c']:4.0f} {v['shots']:3d} | {v['sim_rise_ms']:8.2f}"
            f" {v['mean_d_rise_ms']:+7.3f} {v['max_abs_d_rise_ms']:7.3f} | {v['sim_overshoot_pct']:6.2f}"
            f" {v['mean_d_overshoot_pts']:+7.3f} {v['max_abs_d_overshoot_pts']:7.3f} |"
            f" {v['steps_on_clock']:>7}/{v['steps_on_lost_pulse']:<8} | {v['dead_time_us_mean']:4.0f}"
            f" {v['max_abs_d_rise_vs_dead_time_ms']:.3f} {v['max_abs_d_overshoot_vs_dead_time_pts']:.3f}"
        )
    print(
        "  (d = over LCM - simulated; rise in ms, M in points of %; the last columns compare with the lock-step"
        " simulation given the shot's measured dead time: pulse -> command p50 + the command's age at the plant)"
    )
    for f in sh["not_done"]:
        seen = "cyclictest saw a stall during it" if f["cyclictest_stall"] else "NO stall seen by cyclictest"
        print(f"  not DONE: {f['site']} {f['outcome']} {f['fault']}: {f['reason']} ({seen})")
    print(f"\nlogs and JSON: {r['logs']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="length of the run, s (default 30)")
    ap.add_argument("--shots-per-site", type=int, default=5, help="shots on a site before the next (default 5)")
    ap.add_argument("--duration-ms", type=float, default=100.0, help="closed-loop time of each shot (default 100)")
    ap.add_argument(
        "--tick",
        choices=("probe", "clock"),
        default="probe",
        help="the engine's tick: locked to the probe (default) or the free-running clock",
    )
    ap.add_argument("--priority", type=int, default=80, help="SCHED_FIFO priority of both (default 80)")
    ap.add_argument("--stall-us", type=float, default=500.0, help="a wake-up later than this is a stall")
    ap.add_argument("--match-ms", type=float, default=5.0, help="stalls this close in time are the same")
    ap.add_argument("--lcm-url", default="udpm://239.255.76.69:7671?ttl=0")
    ap.add_argument("--config", default=str(REPO / "config" / "paper_pid.toml"))
    ap.add_argument("--cyclictest", default=shutil.which("cyclictest") or "/usr/bin/cyclictest")
    ap.add_argument("--out", help="directory for logs and results.json (default: a new temporary one)")
    args = ap.parse_args(argv)
    if args.seconds < 8:
        ap.error("--seconds must be at least 8")
    if not Path(args.cyclictest).exists():
        print("cyclictest not found: `make setup` installs Debian's rt-tests", file=sys.stderr)
        return 1
    try:
        r = run(args)
    except (RuntimeError, OSError) as e:
        print(f"bench_loop_timing: {e}", file=sys.stderr)
        return 1
    report(r)
    (Path(r["logs"]) / "results.json").write_text(json.dumps(r, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
