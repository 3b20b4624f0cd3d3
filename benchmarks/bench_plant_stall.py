#!/usr/bin/env python3
"""A host stall, made on purpose: the plant (or the engine) held by SIGSTOP for --hold-ms at a random instant
of the rise, in the conditions of tests/python/test_lcmlog_lcm.py (the paper's PID, the paper's second site,
tau 20 ms, kappa 0.553 degC/mW, probe noise 0.3 degC, 200 ms shots at 35/40/45 degC, lcm-logger recording).

Per shot: the outcome and fault, and what Box-Jenkins identification from the log (tools/identify.py
--lcm-log --select bj) makes of the site. With --bin-dir an older build's engine and plant can be compared
with the current one: a plant that does not advance the probe's sequence number for the pulses it missed
while held (before commit ad587ec) makes the late samples look contiguous, which faults shots as
implausible or, when the shot ends, gives the log a time axis short by the hold.

Engine and plant as two processes over LCM udpm (ttl=0, a random port on 239.255.76.70). Prints the table,
writes JSON; asserts nothing.

    .venv/bin/python benchmarks/bench_plant_stall.py [--engines 8] [--hold-ms 3] [--who plant]
        [--bin-dir build] [--json out/bench_plant_stall.json]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_lcm_spread import relaxed_config  # the tests' 20 ms OA timeout and 50 ms step gap
from retherm.processes import ProcessGroup
from retherm.transport import EngineClient, ShotOutcome, free_lcm_url

ROOT = Path(__file__).resolve().parents[1]
TAU_MS, KAPPA, NOISE_C, AIMS = 20.0, 0.553, 0.3, (35.0, 40.0, 45.0)


def one_engine(d: Path, bin_dir: str | None, config: Path, hold_ms: float, who: str, rng) -> list[dict]:
    url = free_lcm_url("239.255.76.70")
    log = d / "run.lcmlog"
    rows = []
    with ProcessGroup(d, bin_dir=bin_dir) as group:
        group.start_logger(log, url)
        engine = group.start_engine(config, url, extra=["--status-hz", "50"])
        plant = group.start_plant(TAU_MS, KAPPA, url, noise_c=NOISE_C, seed=3)
        with EngineClient(url) as client:
            client.wait_for_status(5.0)
            time.sleep(0.1)
            for i, aim in enumerate(AIMS):
                shot_id = 100 + i
                sid = client.request_shot(aim, 200.0, shot_id=shot_id)
                at_s = rng.uniform(0.005, 0.060)  # after the 3 ms calibration, during the rise
                held = None
                if hold_ms > 0:
                    client.spin(at_s)
                    target = plant if who == "plant" else engine
                    os.kill(target.popen.pid, signal.SIGSTOP)
                    time.sleep(hold_ms * 1e-3)
                    os.kill(target.popen.pid, signal.SIGCONT)
                    held = at_s * 1e3
                msg = client.wait_result(sid, 3.0)
                out = ShotOutcome.from_message(msg) if msg is not None else None
                rows.append(
                    {
                        "shot_id": shot_id,
                        "aim_c": aim,
                        "held_at_ms": held,
                        "outcome": out.outcome if out else "no result",
                        "fault": out.fault if out else "",
                        "reason": out.reason[:160] if out else "no result within 3 s",
                    }
                )
                client.reset()
                time.sleep(0.25)  # 12 tau: back to room temperature, where calibration assumes it
            client.spin(0.3)
        group.close()
    models = d / "models.json"
    r = subprocess.run(
        [sys.executable, str(ROOT / "tools/identify.py"), "--lcm-log", str(log), "--out", str(models)]
        + ["--select", "bj", "--no-progress"],
        capture_output=True,
        text=True,
    )
    by_id = {}
    if r.returncode == 0:
        for ds in json.loads(models.read_text())["datasets"]:
            bj = ds["models"].get("bj")
            m = re.search(r":shot(\d+)$", ds["name"])  # lcmlog names a shot's data set <log>:shot<id>
            if bj and m:
                by_id[int(m.group(1))] = (bj["tau_ms"] / TAU_MS - 1.0, bj["kappa"] / KAPPA - 1.0)
    for row in rows:
        e = by_id.get(row["shot_id"])
        row["bj_tau_err"] = e[0] if e else None
        row["bj_kappa_err"] = e[1] if e else None
        row["identified"] = e is not None
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--engines", type=int, default=8, help="engine-plant pairs, 3 shots each (default 8)")
    ap.add_argument("--hold-ms", type=float, default=3.0, help="how long the process is held (default 3; 0: never)")
    ap.add_argument("--who", choices=("plant", "engine"), default="plant", help="the process held (default plant)")
    ap.add_argument("--bin-dir", help="where retherm-engine and retherm-plant are (default: the build's)")
    ap.add_argument("--seed", type=int, default=7, help="of the hold instants (default 7)")
    ap.add_argument("--json", type=Path, help="write the shots here")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    if args.engines < 1 or args.hold_ms < 0:
        ap.error("--engines must be at least 1 and --hold-ms not negative")
    rng = random.Random(args.seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        # a held plant of a few ms must not fault the shot on its timeout: measured is what the engine makes of it
        config = relaxed_config(Path(tmp))
        for k in range(args.engines):
            d = Path(tmp) / f"e{k}"
            d.mkdir()
            rows += one_engine(d, args.bin_dir, config, args.hold_ms, args.who, rng)
            if not args.no_progress:
                print(f"\rengine {k + 1}/{args.engines}", end="", file=sys.stderr, flush=True)
    if not args.no_progress:
        print(file=sys.stderr)
    done = [r for r in rows if r["outcome"] == "DONE"]
    errs = np.array([abs(r["bj_tau_err"]) for r in done if r["bj_tau_err"] is not None])
    print(f"{args.who} held {args.hold_ms:g} ms once a shot ({args.bin_dir or 'this build'}): {len(rows)} shots")
    print(f"  DONE {len(done)}; faulted {sum(r['outcome'] != 'DONE' for r in rows)}:")
    for r in rows:
        if r["outcome"] != "DONE":
            print(f"    shot {r['shot_id']} held at {r['held_at_ms']:.0f} ms: {r['outcome']} {r['reason']}")
    if errs.size:
        print(
            f"  identified {errs.size} of the DONE shots: BJ |tau error| median {np.median(errs):.1%},"
            f" max {errs.max():.1%}, over 6 %: {int((errs > 0.06).sum())}"
        )
    print(f"  DONE but not identified (skipped by the log reader): {sum(not r['identified'] for r in done)}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)}, "shots": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
