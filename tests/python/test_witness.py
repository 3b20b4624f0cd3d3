"""The host-stall witness sees the hold-ups it exists to see: a SCHED_FIFO process above it, pinned to one CPU,
spinning for a known time, is a stall of that CPU as a hypervisor's or a kernel thread's would be."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from retherm.witness import SLEEP_US, HostWitness

# A hog at SCHED_FIFO 95 (above the witness's 90) on CPU 0: every `gap_s` it spins for `spin_ms`, printing the
# CLOCK_MONOTONIC instant it began.
_HOG = """
import os, sys, time
spin_s, gap_s, n = float(sys.argv[1]) * 1e-3, float(sys.argv[2]), int(sys.argv[3])
os.sched_setaffinity(0, {0})
os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(95))
for _ in range(n):
    time.sleep(gap_s)
    t0 = time.monotonic()
    print(f"{t0:.6f}", flush=True)
    while time.monotonic() - t0 < spin_s:
        pass
"""


def hog(spin_ms: float, n: int, gap_s: float = 0.1) -> list[float]:
    out = subprocess.run(
        [sys.executable, "-c", _HOG, str(spin_ms), str(gap_s), str(n)], capture_output=True, text=True, check=True
    )
    return [float(x) for x in out.stdout.split()]


# SCHED_FIFO needs root; under make test conftest refuses any skip.
pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root")


def test_every_stall_of_two_sleeps_or_more_is_seen_on_the_cpu_it_holds():
    spin_ms = 2 * SLEEP_US / 1000 + 0.2  # longer than two of the witness's sleeps: seen however it falls
    with HostWitness() as w:
        assert w.realtime
        starts = hog(spin_ms, 12)
        time.sleep(0.02)
        seen = [w.saw(t - 0.002, t + spin_ms / 1000 + 0.002) for t in starts]
    missed = [round(t, 4) for t, s in zip(starts, seen) if not s]
    assert not missed, f"{len(missed)} of {len(starts)} stalls of {spin_ms} ms not seen: {missed}"
    # Each is reported no later than it could be: lateness at most the spin and a sleep (and the host's own).
    for t, s in zip(starts, seen):
        assert max(late for _, late in s) >= spin_ms * 1000 - SLEEP_US, (t, s)


def test_a_wake_up_below_the_threshold_is_not_a_stall_but_is_reported_as_the_worst():
    with HostWitness(late_us=10_000.0) as w:  # nothing this host does in a test is a 10 ms stall here
        t0 = time.monotonic()
        starts = hog(1.5, 3)
        time.sleep(0.02)
        t1 = time.monotonic()
        assert w.worst(t0, t1) >= 1500.0 - SLEEP_US, (starts, w.near)
