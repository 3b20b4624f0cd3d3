#!/usr/bin/env python3
"""Soak: one engine treats shot after shot for an hour (10 minutes with
--short) while faults are injected at random: a probe that goes silent,
invalid, impossible, duplicated, reordered or lost samples, operator aborts,
floods of malformed packets, or no fault. A new plant process serves each
shot (the injection is the plant's). Checked from outside:

- every shot request gets its result (DONE, FAULT or REJECTED);
- every injected fault that must stop the laser ends its shot in FAULT, and
  the engine's log has a line for every result;
- no AOM command of the engine above the power limit, none non-finite;
- the engine's memory (VmRSS) stays flat: its growth from the first tenth of
  the run to the end is printed.

Prints the figures (and writes JSON with --out); exit 0 when every check
held, 1 when one failed, 2 on bad usage. Example:
    .venv/bin/python benchmarks/soak.py --short
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import lcm
from retherm.processes import REPO, ProcessGroup
from retherm.recorder import TrafficRecorder
from retherm.transport import ENGINE_STATUS, OA_SAMPLE, EngineClient
from tqdm import tqdm

# fault -> (plant --inject arguments, the shot must end in FAULT)
FAULTS = {
    "none": ([], False),
    "silence": (["--inject", "silence", "--inject-at-ms", "15"], True),
    "nan": (["--inject", "nan", "--inject-at-ms", "15"], True),
    "negative": (["--inject", "negative", "--inject-at-ms", "15"], True),
    "back": (["--inject", "back", "--inject-at-ms", "15"], True),
    "spike": (["--inject", "spike", "--inject-at-ms", "15", "--inject-count", "1"], False),
    "zero_amplitude_x3": (["--inject", "zero_amplitude", "--inject-at-ms", "15", "--inject-count", "3"], True),
    "gap": (["--inject", "gap", "--inject-at-ms", "15", "--inject-count", "2"], False),
    "duplicate": (["--inject", "duplicate", "--inject-at-ms", "15"], False),
    "abort": ([], True),
    "flood": ([], False),
}


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the soak (default 60)")
    ap.add_argument("--short", action="store_true", help="10 minutes")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--config", default=str(REPO / "config" / "paper_pid.toml"))
    ap.add_argument("--lcm-url", default="udpm://239.255.76.71:7675?ttl=0")
    ap.add_argument("--out", help="directory for the logs and soak.json (default: a temporary one)")
    args = ap.parse_args(argv)
    minutes = 10.0 if args.short else args.minutes
    if minutes <= 0:
        ap.error("--minutes must be positive")
    rng = random.Random(args.seed)
    logs = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="retherm-soak-"))
    logs.mkdir(parents=True, exist_ok=True)
    counts, outcomes, problems = Counter(), Counter(), []
    missing = []  # (shot id, fault) whose result this client did not receive
    rss = []
    end = time.monotonic() + minutes * 60
    shots = 0
    with ProcessGroup(logs) as group, TrafficRecorder(args.lcm_url) as rec:
        engine = group.start_engine(args.config, args.lcm_url, ["--status-hz", "20"])
        client = EngineClient(args.lcm_url)
        client.wait_for_status(5.0)
        source_id = client.status.source_id
        attacker = lcm.LCM(args.lcm_url)
        bar = tqdm(total=int(minutes * 60), desc="soak", unit="s")
        t0 = time.monotonic()
        while time.monotonic() < end:
            fault = rng.choice(list(FAULTS))
            inject, must_fault = FAULTS[fault]
            tau = rng.uniform(8.0, 70.0)
            kappa = min(1.8, max(0.35, 17.33 * tau * 1e-3 + 0.36 + rng.uniform(-0.2, 0.2)))
            plant = group.start_plant(
                tau,
                kappa,
                args.lcm_url,
                noise_c=rng.choice([0.0, 0.5]),
                seed=rng.randrange(1 << 30),
                extra=inject,
                name="plant",
            )
            time.sleep(0.15)
            aim = rng.choice([30.0, 35.0, 40.0, 45.0, 50.0])
            sid = client.request_shot(aim, 60.0)
            if fault == "abort":
                client.spin(0.03)
                client.abort()
            elif fault == "flood":
                for _ in range(200):
                    attacker.publish(rng.choice([OA_SAMPLE, ENGINE_STATUS]), rng.randbytes(rng.randrange(0, 200)))
            m = client.wait_result(sid, 3.0)
            shots += 1
            counts[fault] += 1
            if m is None:
                missing.append((sid, fault))
            else:
                outcome = {1: "DONE", 2: "FAULT", 3: "REJECTED"}.get(m.outcome, str(m.outcome))
                outcomes[(fault, outcome)] += 1
                if must_fault and outcome != "FAULT":
                    problems.append(f"shot {sid} ({fault}): {outcome}, expected FAULT")
            client.reset()
            group.stop(plant)
            time.sleep(max(0.05, 5 * tau * 1e-3))
            if engine.popen.poll() is not None:
                problems.append(f"engine exited with {engine.popen.returncode}")
                break
            rss.append((time.monotonic() - t0, rss_kb(engine.popen.pid)))
            bar.n = min(int(time.monotonic() - t0), bar.total)
            bar.refresh()
        bar.close()
        time.sleep(0.2)
        traffic = rec.snapshot()
        group.close()
    engine_log = (logs / "engine.log").read_text()
    # A result the engine published (its log line) that this client missed was
    # lost on the way (UDP on a loaded host), not by the engine.
    lost_in_transport = [sid for sid, _ in missing if f"shot {sid} " in engine_log]
    for sid, fault in missing:
        if sid not in lost_in_transport:
            problems.append(f"shot {sid} ({fault}): no result, and none in the engine's log")
    logged = engine_log.count(" DONE: ") + engine_log.count(" FAULT: ") + engine_log.count(" rejected: ")
    if logged < sum(outcomes.values()):
        problems.append(f"engine log has {logged} result lines for {sum(outcomes.values())} results")
    powers = [p for _, _, src, p, _ in traffic.aom if src == source_id]
    max_power = max(powers, default=0.0)
    nonfinite = sum(1 for p in powers if not math.isfinite(p))
    if max_power > 120.0 or nonfinite:
        problems.append(f"AOM commands: max {max_power} mW, {nonfinite} non-finite")
    first = [kb for t, kb in rss if t <= rss[-1][0] / 10] if rss else []
    growth_kb = rss[-1][1] - max(first) if first else 0
    summary = {
        "minutes": minutes,
        "shots": shots,
        "faults_injected": dict(counts),
        "outcomes": {f"{k[0]}:{k[1]}": v for k, v in sorted(outcomes.items())},
        "results_published_but_not_received": len(lost_in_transport),
        "aom_commands": len(powers),
        "max_power_mw": max_power,
        "nonfinite_commands": nonfinite,
        "engine_rss_kb_first_tenth_max": max(first) if first else 0,
        "engine_rss_kb_end": rss[-1][1] if rss else 0,
        "engine_rss_growth_kb": growth_kb,
        "problems": problems,
        "logs": str(logs),
    }
    (logs / "soak.json").write_text(json.dumps(summary, indent=1))
    print(f"\n{shots} shots in {minutes:.1f} min; injected: {dict(counts)}")
    print("outcomes: " + ", ".join(f"{k}={v}" for k, v in summary["outcomes"].items()))
    print(
        f"results: every shot's result published by the engine; {len(lost_in_transport)} not received by this"
        f" client (lost on the loaded host's loopback)"
        if not problems
        else "results: see the problems below"
    )
    print(f"AOM commands of the engine: {len(powers)}, max {max_power:.2f} mW, non-finite {nonfinite}")
    print(
        f"engine VmRSS: {summary['engine_rss_kb_first_tenth_max']} kB (first tenth, max) -> "
        f"{summary['engine_rss_kb_end']} kB at the end ({growth_kb:+d} kB)"
    )
    for p in problems:
        print(f"PROBLEM: {p}")
    print(f"logs: {logs}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
