"""An independent witness of host stalls.

A process of its own (a thread of the caller's would wait for the GIL and report the caller's own Python as
stalls), SCHED_FIFO when allowed, like the engine's control thread, sleeping 0.5 ms at a time and reporting each
wake-up later than a threshold with its CLOCK_MONOTONIC instant. The engine's own timing report is no evidence
of the host's guilt (an engine regression looks exactly like a stall there); this is. Tests may measure a
timing figure again only after the witness saw a stall during the attempt; benchmarks say which of their
shots a stall the witness saw may explain.

>>> with HostWitness() as w:  # doctest: +SKIP
...     t0 = time.monotonic(); run_a_shot(); late = w.saw(t0, time.monotonic())
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

__all__ = ["HostWitness", "SLEEP_US"]

SLEEP_US = 500.0  # the witness's sleep between wake-ups (see _WITNESS)
# Wake-ups later than this but not `late_us` are kept apart (`near`): not a stall, but what a failure's
# message reports, so that a figure off with "no stall seen" says how close the host came.
NEAR_US = 200.0

# The witness process: sleeps argv[4] us at a time, prints each wake-up more than argv[1] us late; SCHED_FIFO at
# priority argv[2], above the engine's threads (80, 79) and the plant's (70, 69): a witness below them
# reports their own work as stalls (seen: hundreds a shot at priority 50), above them only what holds
# up the host. One per CPU (argv[3]), as cyclictest -a: on a VM one virtual CPU stalls while the other
# runs on, and a single witness on the running one would see nothing. A hold-up of D that begins between
# two wake-ups shows as a wake-up late by D minus the rest of the sleep: with 1 ms sleeps a 1 ms stall was
# seen more than 0.5 ms late only 35 of 40 times, a 0.6 ms one 11 of 40 (a SCHED_FIFO 95 hog pinned to one
# CPU, 2026-12-21); with 0.5 ms sleeps (SLEEP_US) every stall of 1 ms or more is seen (40 of 40), 0.8 ms 31
# of 40, for ~6 % of each CPU (a wake-up costs ~30 us of Python).
_WITNESS = """
import os, sys, time
late_us = float(sys.argv[1])
cpu = int(sys.argv[3])
sleep_s = float(sys.argv[4]) * 1e-6
if cpu >= 0:
    os.sched_setaffinity(0, {cpu})
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[2])))
    print("realtime", flush=True)
except (OSError, AttributeError):
    print("not realtime", flush=True)
while True:
    t0 = time.monotonic()
    time.sleep(sleep_s)
    late = (time.monotonic() - t0 - sleep_s) * 1e6
    if late > late_us:
        print(f"{t0:.6f} {late:.0f}", flush=True)
"""


class HostWitness:
    """A witness of host stalls independent of the engine and of the test's own process: a child process
    per CPU (SCHED_FIFO at `priority` when allowed, above the engine's and the plant's threads) that
    sleeps `sleep_us` at a time and reports every wake-up more than `late_us` late, on CLOCK_MONOTONIC.
    `saw(t0, t1)`: the stalls it saw between two monotonic instants; `worst(t0, t1)`: its latest wake-up there
    when later than NEAR_US (0 otherwise), stall or not.

    Use as a context manager; `stalls` is the list of (monotonic s, lateness us) seen so far."""

    def __init__(self, late_us: float = 500.0, priority: int = 90, sleep_us: float = SLEEP_US):
        self.late_us = late_us
        self.priority = priority
        self.sleep_us = sleep_us
        self.stalls: list[tuple[float, float]] = []
        self.near: list[tuple[float, float]] = []
        self.realtime = False
        self._procs = []
        self._readers = []

    def __enter__(self) -> HostWitness:
        import os

        from retherm.processes import _die_with_parent  # the witness never outlives its caller

        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [-1]
        self._procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    _WITNESS,
                    str(min(self.late_us, NEAR_US)),
                    str(self.priority),
                    str(cpu),
                    str(self.sleep_us),
                ],
                stdout=subprocess.PIPE,
                text=True,
                bufsize=1,
                preexec_fn=_die_with_parent,
            )
            for cpu in cpus
        ]
        self.realtime = all(p.stdout.readline().strip() == "realtime" for p in self._procs)

        def read(proc):
            for line in proc.stdout:
                t, late = (float(x) for x in line.split())
                (self.stalls if late > self.late_us else self.near).append((t, late))

        self._readers = [threading.Thread(target=read, args=(p,), daemon=True) for p in self._procs]
        for r in self._readers:
            r.start()
        return self

    def __exit__(self, *exc) -> None:
        for p in self._procs:
            p.kill()
            p.wait()
        for r in self._readers:
            r.join(1.0)
        for p in self._procs:
            p.stdout.close()

    def wait_quiet(self, quiet_s: float = 1.0, timeout_s: float = 20.0) -> bool:
        """Wait until the witness has seen no stall for `quiet_s` (at most `timeout_s`): this VM stalls in
        bursts of a minute or two, and an attempt started inside one is stalled again. Returns whether the
        host calmed."""
        end = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            last = max((t for t, _ in self.stalls), default=-1e9)
            if now - last >= quiet_s:
                return True
            if now >= end:
                return False
            time.sleep(min(0.1, end - now))

    def saw(self, t0: float, t1: float) -> list[tuple[float, float]]:
        """The stalls the witness saw between monotonic instants `t0` and `t1` (its reports may trail by a
        few ms: call after the shot's result is in)."""
        time.sleep(0.005)
        return [s for s in self.stalls if t0 <= s[0] <= t1]

    def worst(self, t0: float, t1: float) -> float:
        """The witness's latest wake-up between monotonic instants `t0` and `t1`, us, stall or not (0: none
        later than NEAR_US)."""
        time.sleep(0.005)
        return max((late for t, late in self.stalls + self.near if t0 <= t <= t1), default=0.0)
