"""Is this host fit to treat? The checks of ``retherm-check-host`` and ``retherm-launch``'s gate.

What it does
------------
1. Reads what a lab's host must have, each a :class:`Check` (``ok`` / ``warn`` / ``fail`` with its reason):
   a PREEMPT_RT kernel, isolated / nohz_full cores, the CPU frequency governor, SMT, RT throttling,
   ``ulimit -r`` (RLIMIT_RTPRIO) and RLIMIT_MEMLOCK for a non-root engine, and a route for the LCM
   multicast group (on ``lo`` for a host-only bus). Every reader takes a root directory (``/`` on the host, a
   fake tree in the tests).
2. Measures, for the same seconds and side by side,

   - cyclictest (Debian's rt-tests): one thread pinned to each CPU (``-a -t``), SCHED_FIFO at the engine's
     control-thread priority (80), memory locked (``-m``), a 1000 us period, its histogram in 1 us bins to a
     file and every wake-up later than :data:`SPIKE_US` with its CLOCK_MONOTONIC instant (``--spike``);
   - a loopback LCM probe stream: a child process publishing a 24-byte message (``RETHERM_HOST_CHECK``,
     magic, sequence number, CLOCK_MONOTONIC stamp) at 3 kHz, the OA probe's rate, on the LCM URL (only
     ``udpm://239.255.X.Y:PORT?ttl=0``: nothing leaves the host), SCHED_FIFO 70 as the plant's probe
     thread when allowed, and a receiver process (SCHED_FIFO 79, the engine's receive thread) that
     records every arrival: transit latency, gaps between arrivals, lost and duplicated messages.
3. Projects the share of shots that a host stall would fault (below), and gives the verdict: **unfit**
   when any check fails or the projected share exceeds ``max_fault_share`` (default 1 %), else **fit**.

How the projection is computed
------------------------------
A healthy shot faults on a host stall in two ways (``transport.HOST_STALL_FAULTS``): no OA sample for
longer than ``[supervisor] oa_timeout_ms`` (2 ms in ``paper_pid.toml``), or control steps further apart than
``step_gap_max_ms`` (5 ms). Read from the config given (``LoadEngineConfigFile``), the events counted are

- in the LCM stream: a gap between two arrivals longer than the OA timeout (the stream has the probe's
  rate and goes through the same transport, so such a gap is what the engine would see as silence), or
  longer than the step gap (a stall that long holds the control thread too);
- in cyclictest: a wake-up later than the OA timeout (a CPU held that long holds the probe or the receive
  thread on it), or later than the step gap less the control period (a step delayed that much is that
  far from the previous one).

Events from both sources and both limits less than :data:`MERGE_MS` apart are one stall (the clocks are
the same, CLOCK_MONOTONIC; a burst of stalls each less than that after the last is one long one). With ``k``
stalls in the ``T`` seconds measured, the rate is ``r = k / T`` and the share of shots of ``shot_s`` (200 ms
by default) that would fault is, for stalls arriving independently (Poisson),
``p = 1 - exp(-r * (shot_s + l))``, ``l`` the stalls' mean length (a stall begun before the shot and still
holding at its start faults it too; for stalls of a few ms this is ``1 - exp(-r * shot_s)``): the figure the
verdict uses. Beside it:

- ``fault_share_upper95``: the same with the 95 % upper confidence bound of the rate (Poisson, ``k``
  events in ``T``; 3 / T for none): a 60 s run that saw nothing cannot say better than 1 % for 200 ms shots;
- ``fault_share_windowed``: the share of all shot start instants in the record whose shot overlaps a stall,
  counted on the record itself (no Poisson assumption; smaller than ``p`` when stalls come in bursts, as
  on this VM).

What it cannot see, honestly: cyclictest sees a stall as a wake-up late by the stall less what was left of
its sleep, so it counts fewer stalls than there were (a lower bound); the probe is Python, whose own
scheduling adds to its gaps (pessimistic on a quiet host); the engine's and the plant's own work is not
running during the check; and a stall rarer than once in ``T`` goes unseen (hence the upper bound).
"""

from __future__ import annotations

import array
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

__all__ = ["CHANNEL", "Check", "Cyclictest", "StreamRecord", "find_cyclictest"]
__all__ += ["parse_histogram", "parse_spikes", "poisson_share", "project", "rate_upper95", "run_check"]
__all__ += ["static_checks", "stalls", "verdict", "windowed_share"]

OK, WARN, FAIL = "ok", "warn", "fail"
#: the probe stream's channel (raw bytes, no retherm process listens to it)
CHANNEL = "RETHERM_HOST_CHECK"
PROBE_HZ = 3000.0  # the OA probe's rate
CONTROL_PRIORITY = 80  # the engine's control thread (cpp/apps/engine_main.cc --priority)
SENDER_PRIORITY = 70  # the plant's probe thread
RECEIVER_PRIORITY = 79  # the engine's receive thread
INTERVAL_US = 1000  # cyclictest's period, the control period
HISTOGRAM_US = 20000  # cyclictest's histogram size (longer wake-ups are overflows)
SPIKE_US = 500  # cyclictest lists every wake-up later than this with its instant
MERGE_MS = 10.0  # stalls closer than this are one
MEMLOCK_MIN_BYTES = 64 << 20  # below this a non-root engine's mlockall(MCL_CURRENT | MCL_FUTURE) is refused
_MAGIC = b"RTHCHK01"
_FMT = "<8sqq"  # magic, seq, CLOCK_MONOTONIC ns at publication
_QS = (("p50", 0.5), ("p99", 0.99), ("p99.9", 0.999))
_BAR = "{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total} s"


@dataclass
class Check:
    """One thing the host must have: ``status`` ok / warn / fail and why."""

    name: str
    status: str
    reason: str


def _read(root: Path | str, rel: str) -> str | None:
    try:
        return (Path(root) / rel).read_text().strip()
    except OSError:
        return None


# --------------------------------------------------------------------------- the host's configuration


def check_preempt_rt(root: Path | str = "/", uname_version: str | None = None) -> Check:
    """A PREEMPT_RT kernel: /sys/kernel/realtime is 1, or ``uname -v`` says PREEMPT_RT."""
    version = os.uname().version if uname_version is None else uname_version
    if _read(root, "sys/kernel/realtime") == "1":
        return Check("preempt_rt", OK, "PREEMPT_RT kernel (/sys/kernel/realtime = 1)")
    if "PREEMPT_RT" in version:
        return Check("preempt_rt", OK, f"PREEMPT_RT kernel ({version})")
    why = (
        f"not a PREEMPT_RT kernel (uname -v: {version!r}; no /sys/kernel/realtime): the kernel may hold the"
        " engine's SCHED_FIFO threads for milliseconds (Debian: linux-image-rt-amd64)"
    )
    return Check("preempt_rt", FAIL, why)


def check_isolation(root: Path | str = "/") -> Check:
    """Isolated (isolcpus=) or nohz_full cores for the engine's threads."""
    isolated = _read(root, "sys/devices/system/cpu/isolated") or ""
    nohz = _read(root, "sys/devices/system/cpu/nohz_full") or ""
    if isolated or nohz:
        return Check("isolated_cores", OK, f"isolated CPUs {isolated or 'none'}, nohz_full {nohz or 'none'}")
    why = (
        "no isolated or nohz_full CPUs: the engine's threads share every CPU with the rest of the host"
        " (kernel command line isolcpus=, nohz_full=, and pin the engine there)"
    )
    return Check("isolated_cores", WARN, why)


def check_governor(root: Path | str = "/") -> Check:
    """The CPU frequency governor of every CPU: performance (absent on a VM: warn)."""
    found = {}
    for p in sorted((Path(root) / "sys/devices/system/cpu").glob("cpu[0-9]*/cpufreq/scaling_governor")):
        found[p.parent.parent.name] = _read(p.parent, "scaling_governor") or "?"
    if not found:
        why = "no cpufreq scaling_governor (a VM, or frequency scaling off in the firmware): not checked"
        return Check("cpu_governor", WARN, why)
    other = {cpu: g for cpu, g in found.items() if g != "performance"}
    if not other:
        return Check("cpu_governor", OK, f"performance on all {len(found)} CPUs")
    listed = ", ".join(f"{cpu} {g}" for cpu, g in sorted(other.items()))
    why = (
        f"governor not performance on {listed}: frequency changes delay wake-ups"
        " (cpupower frequency-set -g performance)"
    )
    return Check("cpu_governor", FAIL, why)


def check_smt(root: Path | str = "/") -> Check:
    """SMT (hyper-threading): a sibling's work slows the engine's core."""
    active = _read(root, "sys/devices/system/cpu/smt/active")
    if active is None:
        return Check("smt", OK, "no SMT control in /sys (no SMT)")
    if active == "0":
        return Check("smt", OK, "SMT inactive")
    why = "SMT active: a sibling thread's work delays the engine's core (nosmt, or isolate both siblings)"
    return Check("smt", WARN, why)


def check_rt_throttling(root: Path | str = "/") -> Check:
    """RT throttling (sched_rt_runtime_us): -1 is off; otherwise a note."""
    runtime = _read(root, "proc/sys/kernel/sched_rt_runtime_us")
    period = _read(root, "proc/sys/kernel/sched_rt_period_us") or "1000000"
    if runtime is None:
        return Check("rt_throttling", WARN, "no /proc/sys/kernel/sched_rt_runtime_us: not checked")
    if runtime == "-1":
        return Check("rt_throttling", OK, "RT throttling off (sched_rt_runtime_us = -1)")
    why = (
        f"note: RT throttling on (sched_rt_runtime_us {runtime} of {period}): SCHED_FIFO threads are held after"
        " using that much of a period; the engine's use a few %, so only a runaway one would be"
    )
    return Check("rt_throttling", OK, why)


def _limit(value: int) -> str:
    return "unlimited" if value == resource.RLIM_INFINITY else str(value)


def check_limits(
    euid: int | None = None, rtprio: int | None = None, memlock: int | None = None, priority: int = CONTROL_PRIORITY
) -> list[Check]:
    """RLIMIT_RTPRIO and RLIMIT_MEMLOCK (soft limits) for a non-root engine; as root both are ok."""
    euid = os.geteuid() if euid is None else euid
    rtprio = resource.getrlimit(resource.RLIMIT_RTPRIO)[0] if rtprio is None else rtprio
    memlock = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0] if memlock is None else memlock
    if euid == 0:
        note = "root: SCHED_FIFO and mlockall are allowed whatever the limit"
        return [
            Check("rlimit_rtprio", OK, f"{note} (ulimit -r {_limit(rtprio)})"),
            Check("rlimit_memlock", OK, f"{note} (ulimit -l {_limit(memlock)})"),
        ]
    if rtprio == resource.RLIM_INFINITY or rtprio >= priority:
        rt = Check("rlimit_rtprio", OK, f"ulimit -r {_limit(rtprio)} >= {priority}")
    else:
        why = f"ulimit -r is {rtprio} < {priority}: the engine cannot run its control thread SCHED_FIFO {priority}"
        rt = Check("rlimit_rtprio", FAIL, why + " (/etc/security/limits.conf: <user> - rtprio 95)")
    if memlock == resource.RLIM_INFINITY:
        mem = Check("rlimit_memlock", OK, "ulimit -l unlimited")
    elif memlock >= MEMLOCK_MIN_BYTES:
        mem = Check("rlimit_memlock", WARN, f"ulimit -l {memlock >> 10} kB: may be too little to lock it all")
    else:
        why = f"ulimit -l is {memlock >> 10} kB: the engine's mlockall(MCL_CURRENT | MCL_FUTURE) is refused"
        mem = Check("rlimit_memlock", FAIL, why + " (/etc/security/limits.conf: <user> - memlock unlimited)")
    return [rt, mem]


def _proc_route_iface(text: str, group: str) -> str | None:
    """The interface of the most specific route in /proc/net/route's `text` covering IPv4 `group`."""
    g = int.from_bytes(bytes(int(x) for x in group.split(".")), "big")
    best = None
    for line in text.splitlines()[1:]:
        f = line.split()
        if len(f) < 8:
            continue
        dest = int.from_bytes(bytes.fromhex(f[1])[::-1], "big")  # little-endian hex
        mask = int.from_bytes(bytes.fromhex(f[7])[::-1], "big")
        if g & mask == dest & mask and (best is None or mask > best[0]):
            best = (mask, f[0])
    return best[1] if best else None


def _ip_route_get(group: str) -> str | None:
    ip = shutil.which("ip")
    if not ip:
        return None
    r = subprocess.run([ip, "route", "get", group], capture_output=True, text=True, timeout=10)
    return r.stdout if r.returncode == 0 else ""


def check_multicast_route(group: str, root: Path | str = "/", ip_output: str | None = None) -> Check:
    """A route for the LCM multicast group, on ``lo`` for a bus that never depends on a network link.

    `ip_output`: ``ip route get GROUP``'s output ('' when it found no route, None when there is no ``ip``:
    then /proc/net/route is read)."""
    source = f"ip route get {group}"
    if ip_output:
        m = re.search(r"\bdev (\S+)", ip_output)
        iface = m.group(1) if m else None
    else:
        text = _read(root, "proc/net/route") if ip_output is None else None
        iface = _proc_route_iface(text, group) if text else None
        source = "/proc/net/route" if ip_output is None else source
    if iface is None:
        why = (
            f"no route for the LCM group {group} ({source}): LCM cannot send"
            " (ip link set lo multicast on; ip route add 239.255.0.0/16 dev lo)"
        )
        return Check("multicast_route", FAIL, why)
    if iface == "lo":
        return Check("multicast_route", OK, f"{group} routed on lo ({source})")
    why = (
        f"{group} routed via {iface}, not lo ({source}): ttl=0 keeps the traffic on this host, but the bus"
        f" stops if {iface} goes down (ip link set lo multicast on; ip route add 239.255.0.0/16 dev lo)"
    )
    return Check("multicast_route", WARN, why)


def static_checks(url: str, root: Path | str = "/", priority: int = CONTROL_PRIORITY) -> list[Check]:
    """Every check that reads the host's configuration (nothing measured)."""
    m = re.match(r"udpm://([\d.]+)", url)
    group = m.group(1) if m else url
    ip_output = _ip_route_get(group) if str(root) == "/" else None
    return [
        check_preempt_rt(root),
        check_isolation(root),
        check_governor(root),
        check_smt(root),
        check_rt_throttling(root),
        *check_limits(priority=priority),
        check_multicast_route(group, root, ip_output),
    ]


# --------------------------------------------------------------------------- cyclictest's output


@dataclass
class Cyclictest:
    """cyclictest's histogram file: 1 us bins summed over its threads, and each thread's figures."""

    counts: list[int]
    total: list[int]
    max_us: list[float]
    avg_us: list[float]
    overflows: list[int]

    @property
    def samples(self) -> int:
        return sum(self.total)

    def quantile(self, q: float) -> float:
        """The `q` quantile of the wake-up latency, us (the histogram's size when in the overflows)."""
        total = sum(self.counts) + sum(self.overflows)
        if total == 0:
            return math.nan
        target = int(q * (total - 1))
        seen = 0
        for us, n in enumerate(self.counts):
            seen += n
            if seen > target:
                return float(us)
        return float(len(self.counts))

    def later_than(self, limit_us: float) -> int:
        """Wake-ups later than `limit_us` (overflows included)."""
        return sum(n for us, n in enumerate(self.counts) if us > limit_us) + sum(self.overflows)


def _numbers(line: str) -> list[float]:
    return [float(x) for x in line.split(":", 1)[1].split()]


def parse_histogram(text: str) -> Cyclictest:
    """cyclictest's ``--histfile``: one column per measuring thread after the bin, ``# Total:``,
    ``# Max Latencies:`` ... lines."""
    counts: list[int] = []
    heads: dict[str, list[float]] = {}
    for line in text.splitlines():
        if line.startswith("#"):
            key = line[1:].split(":", 1)[0].strip()
            if key in ("Total", "Max Latencies", "Avg Latencies", "Histogram Overflows"):
                heads[key] = _numbers(line)
        elif line.strip():
            counts.append(sum(int(x) for x in line.split()[1:]))
    return Cyclictest(
        counts,
        [int(x) for x in heads.get("Total", [])],
        heads.get("Max Latencies", []),
        heads.get("Avg Latencies", []),
        [int(x) for x in heads.get("Histogram Overflows", [])],
    )


_SPIKE = re.compile(r"T:\s*(\d+)\s+Spike:\s+(\d+):\s+TS:\s+(\d+)")


def parse_spikes(text: str) -> list[tuple[int, float, float]]:
    """cyclictest's ``--spike`` lines: (thread, latency us, CLOCK_MONOTONIC us of the late wake-up)."""
    return [(int(t), float(lat), float(ts)) for t, lat, ts in _SPIKE.findall(text)]


# --------------------------------------------------------------------------- the LCM probe stream


@dataclass
class StreamRecord:
    """What the probe's receiver heard: per message, its sequence number, its publication and its arrival
    (CLOCK_MONOTONIC ns)."""

    seq: list[int]
    sent_ns: list[int]
    arrival_ns: list[int]
    sent: int = 0  # what the sender says it published
    foreign: int = 0  # messages on the channel that were not the probe's
    realtime: bool = False  # both probe processes ran SCHED_FIFO

    def gaps(self) -> list[tuple[float, float]]:
        """(start, CLOCK_MONOTONIC s; length, ms) of every interval between two arrivals."""
        a = self.arrival_ns
        return [(a[i - 1] * 1e-9, (a[i] - a[i - 1]) * 1e-6) for i in range(1, len(a))]

    def summary(self) -> dict:
        lat = sorted((a - s) * 1e-3 for a, s in zip(self.arrival_ns, self.sent_ns))
        gaps = sorted(g for _, g in self.gaps())
        unique = len(set(self.seq))
        expected = max(self.sent, max(self.seq) + 1 if self.seq else 0)
        return {
            "sent": self.sent,
            "received": len(self.seq),
            "lost": max(expected - unique, 0),
            "duplicates": len(self.seq) - unique,
            "foreign": self.foreign,
            "realtime": self.realtime,
            "duration_s": (self.arrival_ns[-1] - self.arrival_ns[0]) * 1e-9 if self.arrival_ns else 0.0,
            "latency_us": _quantiles(lat),
            "gap_ms": _quantiles(gaps),
        }


def _quantiles(values: list[float]) -> dict:
    """p50 / p99 / p99.9 / max of sorted `values` (NaN when empty)."""
    n = len(values)
    return {k: values[int(q * (n - 1))] if n else math.nan for k, q in _QS} | {"max": values[-1] if n else math.nan}


# The probe's processes: argv mode (send | recv), URL, channel, end (CLOCK_MONOTONIC s), SCHED_FIFO priority,
# rate (send) or the file for the record (recv). The sender keeps its own period and never bursts after a
# stall (a stall shows as a gap, as the probe's would), and ends with three end markers (seq -1); the
# receiver appends each arrival until a marker or its end.
_PROBE = r"""
import array, json, os, struct, sys, time
import lcm
mode, url, channel, end_s, prio = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), int(sys.argv[5])
FMT, MAGIC = "<8sqq", b"RTHCHK01"
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    rt = True
except (OSError, AttributeError, ValueError):
    rt = False
lc = lcm.LCM(url)
if mode == "send":
    period, seq = 1.0 / float(sys.argv[6]), 0
    nxt = time.monotonic()
    while nxt < end_s:
        now = time.monotonic()
        if nxt > now:
            time.sleep(nxt - now)
        lc.publish(channel, struct.pack(FMT, MAGIC, seq, time.monotonic_ns()))
        seq += 1
        nxt += period
        if time.monotonic() - nxt > period:
            nxt = time.monotonic()
    for _ in range(3):
        lc.publish(channel, struct.pack(FMT, MAGIC, -1, 0))
    print(json.dumps({"sent": seq, "realtime": rt}), flush=True)
else:
    rec = [array.array("q") for _ in range(3)]
    foreign, done = [0], [False]
    def on(_ch, data):
        t = time.monotonic_ns()
        if len(data) != struct.calcsize(FMT) or data[:8] != MAGIC:
            foreign[0] += 1
            return
        _, seq, sent = struct.unpack(FMT, data)
        if seq < 0:
            done[0] = True
            return
        rec[0].append(seq); rec[1].append(sent); rec[2].append(t)
    lc.subscribe(channel, on)
    print(json.dumps({"ready": True}), flush=True)
    while not done[0] and time.monotonic() < end_s:
        lc.handle_timeout(20)
    with open(sys.argv[6], "wb") as f:
        for a in rec:
            array.array("q", [len(a)]).tofile(f)
            a.tofile(f)
    print(json.dumps({"foreign": foreign[0], "realtime": rt}), flush=True)
"""


def read_record(path: Path) -> tuple[list[int], list[int], list[int]]:
    """The receiver's file: three int64 arrays (seq, sent ns, arrival ns), each after its length."""
    out = []
    with open(path, "rb") as f:
        for _ in range(3):
            n = array.array("q")
            n.fromfile(f, 1)
            a = array.array("q")
            a.fromfile(f, n[0])
            out.append(a.tolist())
    return out[0], out[1], out[2]


# --------------------------------------------------------------------------- the projection


@dataclass
class Stall:
    """A host stall: when it began (CLOCK_MONOTONIC s), how long it held (ms), who saw it and which limits
    it crosses."""

    t_s: float
    length_ms: float
    sources: set = field(default_factory=set)


def stalls(
    gaps: list[tuple[float, float]],
    spikes: list[tuple[int, float, float]],
    oa_timeout_ms: float,
    step_gap_ms: float,
    period_ms: float,
) -> list[Stall]:
    """The events that would fault a shot, merged when less than MERGE_MS apart (module docstring): stream
    gaps longer than the OA timeout or the step gap, cyclictest wake-ups later than the OA timeout or the step
    gap less the control period."""
    events = []
    for t, g in gaps:
        if g > oa_timeout_ms:
            events.append(Stall(t, g, {"lcm_oa_timeout"} | ({"lcm_step_gap"} if g > step_gap_ms else set())))
    for _thread, lat_us, ts_us in spikes:
        lat = lat_us * 1e-3
        kinds = {"cyclictest_oa_timeout"} if lat > oa_timeout_ms else set()
        if lat > step_gap_ms - period_ms:
            kinds.add("cyclictest_step_gap")
        if kinds:
            events.append(Stall(ts_us * 1e-6 - lat * 1e-3, lat, kinds))
    merged: list[Stall] = []
    for e in sorted(events, key=lambda e: e.t_s):
        last = merged[-1] if merged else None
        if last is not None and e.t_s - (last.t_s + last.length_ms * 1e-3) < MERGE_MS * 1e-3:
            end = max(last.t_s + last.length_ms * 1e-3, e.t_s + e.length_ms * 1e-3)
            last.length_ms = (end - last.t_s) * 1e3
            last.sources |= e.sources
        else:
            merged.append(Stall(e.t_s, e.length_ms, set(e.sources)))
    return merged


def poisson_share(rate_per_s: float, shot_s: float) -> float:
    """The share of shots of `shot_s` hit by at least one of independent events at `rate_per_s`."""
    return 1.0 - math.exp(-rate_per_s * shot_s)


def rate_upper95(k: int, duration_s: float) -> float:
    """The 95 % upper confidence bound of a Poisson rate with `k` events seen in `duration_s`
    (about 3 / T for none)."""
    from scipy.special import gammaincinv

    return float(gammaincinv(k + 1, 0.95)) / duration_s


def windowed_share(stall_s: list[tuple[float, float]], t0: float, t1: float, shot_s: float) -> float:
    """The share of shot start instants s in [t0, t1 - shot_s] whose shot [s, s + shot_s] overlaps a stall
    [a, b] (CLOCK_MONOTONIC s): s in [a - shot_s, b]."""
    span = t1 - shot_s - t0
    if span <= 0:
        return math.nan
    covered, end = 0.0, -math.inf
    for a, b in sorted(stall_s):
        lo, hi = max(a - shot_s, t0, end), min(b, t1 - shot_s)
        if hi > lo:
            covered += hi - lo
        end = max(end, hi)
    return covered / span


def project(
    gaps: list[tuple[float, float]],
    spikes: list[tuple[int, float, float]],
    window: tuple[float, float],
    oa_timeout_ms: float,
    step_gap_ms: float,
    period_ms: float,
    shot_ms: float,
) -> dict:
    """The share of shots a host stall would fault, from the measured record (module docstring)."""
    t0, t1 = window
    duration = t1 - t0
    found = stalls(gaps, spikes, oa_timeout_ms, step_gap_ms, period_ms)
    shot_s = shot_ms * 1e-3
    rate = len(found) / duration
    mean_s = sum(s.length_ms for s in found) * 1e-3 / len(found) if found else 0.0  # a stall's mean length
    kinds = ("lcm_oa_timeout", "lcm_step_gap", "cyclictest_oa_timeout", "cyclictest_step_gap")
    return {
        "method": (
            f"stalls = LCM probe gaps > {oa_timeout_ms:g} ms (OA timeout) or > {step_gap_ms:g} ms (step gap), and"
            f" cyclictest wake-ups > {oa_timeout_ms:g} ms or > {step_gap_ms - period_ms:g} ms (step gap less the"
            f" {period_ms:g} ms period), merged within {MERGE_MS:g} ms; rate = stalls / {duration:.1f} s;"
            f" fault share = 1 - exp(-rate * ({shot_s:g} s + the stalls' mean length {mean_s * 1e3:.2f} ms))"
        ),
        "shot_ms": shot_ms,
        "oa_timeout_ms": oa_timeout_ms,
        "step_gap_max_ms": step_gap_ms,
        "duration_s": duration,
        "stalls": len(found),
        "stalls_by_kind": {k: sum(k in s.sources for s in found) for k in kinds},
        "longest_stall_ms": max((s.length_ms for s in found), default=0.0),
        "mean_stall_ms": mean_s * 1e3,
        "rate_per_s": rate,
        "rate_upper95_per_s": rate_upper95(len(found), duration),
        "fault_share": poisson_share(rate, shot_s + mean_s),
        "fault_share_upper95": poisson_share(rate_upper95(len(found), duration), shot_s + mean_s),
        "fault_share_windowed": windowed_share([(s.t_s, s.t_s + s.length_ms * 1e-3) for s in found], t0, t1, shot_s),
    }


def verdict(checks: list[Check], projection: dict | None, max_fault_share: float) -> dict:
    """fit / unfit: unfit when any check fails or the projected fault share exceeds `max_fault_share`."""
    reasons = [f"{c.name}: {c.reason}" for c in checks if c.status == FAIL]
    if projection is not None and projection["fault_share"] > max_fault_share:
        reasons.append(
            f"projected fault share {100 * projection['fault_share']:.2f} % of {projection['shot_ms']:g} ms shots"
            f" > {100 * max_fault_share:g} % ({projection['stalls']} stalls in {projection['duration_s']:.1f} s,"
            f" the longest {projection['longest_stall_ms']:.1f} ms)"
        )
    return {
        "fit": not reasons,
        "verdict": "fit" if not reasons else "unfit",
        "reasons": reasons,
        "warnings": [f"{c.name}: {c.reason}" for c in checks if c.status == WARN],
    }


# --------------------------------------------------------------------------- the measurement


def find_cyclictest(given: str | None = None) -> str | None:
    """`given`, else cyclictest on PATH, else /usr/bin/cyclictest; None when it is not there."""
    for path in (given,) if given else (shutil.which("cyclictest"), "/usr/bin/cyclictest"):
        if path and os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    return None


def _cyclictest_argv(cyclictest: str, seconds: int, priority: int, hist: Path) -> list[str]:
    """Memory locked, one thread pinned to each CPU, SCHED_FIFO `priority`, the control period, histogram and
    spikes (the late wake-ups with their instants)."""
    opts = f"-m -a -t -q -p {priority} -i {INTERVAL_US} -D {int(seconds)} -h {HISTOGRAM_US}".split()
    return [cyclictest, *opts, f"--histfile={hist}", f"--spike={SPIKE_US}", "--spike-nodes=100000"]


def _probe(mode: str, url: str, end_s: float, priority: int, last: str) -> subprocess.Popen:
    from retherm.processes import _die_with_parent  # the probe never outlives its caller

    argv = [sys.executable, "-c", _PROBE, mode, url, CHANNEL, f"{end_s:.6f}", str(priority), last]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, text=True, preexec_fn=_die_with_parent)


def _last_json(text: str | None) -> dict:
    import json

    lines = (text or "").strip().splitlines()
    return json.loads(lines[-1]) if lines and lines[-1].startswith("{") else {}


def measure(seconds: int, url: str, cyclictest: str | None, priority: int = CONTROL_PRIORITY, progress=True) -> dict:
    """cyclictest (if given) and the LCM probe stream side by side for `seconds`; a tqdm bar on stderr.

    Returns {"window": (t0, t1) CLOCK_MONOTONIC s, "cyclictest": Cyclictest | None, "spikes": [...],
    "cyclictest_error": str, "stream": StreamRecord, "probe_error": str}."""
    from tqdm import tqdm

    from retherm.processes import _die_with_parent
    from retherm.transport import check_lcm_url

    check_lcm_url(url)
    procs: list[subprocess.Popen] = []
    out: dict = {"cyclictest": None, "spikes": [], "cyclictest_error": "", "probe_error": ""}
    with tempfile.TemporaryDirectory(prefix="retherm-host-check-") as tmp:
        d = Path(tmp)
        try:
            recv = _probe("recv", url, time.monotonic() + seconds + 15.0, RECEIVER_PRIORITY, str(d / "probe.rec"))
            procs.append(recv)
            ready = recv.stdout.readline()
            ct = None
            if cyclictest:
                with open(d / "cyclictest.log", "w") as log:
                    ct = subprocess.Popen(
                        _cyclictest_argv(cyclictest, seconds, priority, d / "cyclictest.hist"),
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        stdin=subprocess.DEVNULL,
                        preexec_fn=_die_with_parent,
                    )
                procs.append(ct)
            t0 = time.monotonic()
            out["window"] = (t0, t0 + seconds)
            send = _probe("send", url, t0 + seconds, SENDER_PRIORITY, str(PROBE_HZ))
            procs.append(send)
            _wait(procs, t0, seconds, tqdm(total=seconds, desc="host check", bar_format=_BAR, disable=not progress))
            sent, got = _last_json(send.communicate(timeout=5)[0]), _last_json(recv.communicate(timeout=5)[0])
            if not ready:
                out["probe_error"] = "the probe's receiver did not start"
            if ct is not None:
                _read_cyclictest(ct, d, out)
            seq, sent_ns, arrival_ns = read_record(d / "probe.rec") if (d / "probe.rec").exists() else ([], [], [])
            out["stream"] = StreamRecord(
                seq,
                sent_ns,
                arrival_ns,
                sent.get("sent", 0),
                got.get("foreign", 0),
                bool(sent.get("realtime") and got.get("realtime")),
            )
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
                if p.stdout:
                    p.stdout.close()
    return out


def _wait(procs: list[subprocess.Popen], t0: float, seconds: int, bar) -> None:
    """Until the sender and cyclictest are done (the receiver stops at the sender's end marker)."""
    deadline = t0 + seconds + 15.0
    while any(p.poll() is None for p in procs) and time.monotonic() < deadline:
        bar.n = min(round(time.monotonic() - t0, 1), seconds)
        bar.refresh()
        time.sleep(0.2)
    bar.n = seconds
    bar.close()


def _read_cyclictest(ct: subprocess.Popen, d: Path, out: dict) -> None:
    log = (d / "cyclictest.log").read_text(errors="replace")
    hist = d / "cyclictest.hist"
    if ct.returncode != 0 or not hist.exists():
        tail = " | ".join(line for line in log.splitlines()[-3:] if line.strip())
        out["cyclictest_error"] = f"cyclictest exited with status {ct.returncode}: {tail or 'no output'}"
        return
    out["cyclictest"] = parse_histogram(hist.read_text())
    out["spikes"] = parse_spikes(log)


# --------------------------------------------------------------------------- the whole check


def check_cyclictest_run(m: dict, seconds: int, priority: int) -> Check:
    """cyclictest measured, or why not."""
    ct = m["cyclictest"]
    if ct is None:
        return Check("cyclictest", FAIL, m["cyclictest_error"] or "cyclictest did not run")
    per_cpu = ", ".join(f"{x:.0f}" for x in ct.max_us)
    why = (
        f"{ct.samples} wake-ups in {seconds} s on {len(ct.total)} CPUs at SCHED_FIFO {priority}; max per CPU"
        f" {per_cpu} us"
    )
    return Check("cyclictest", OK, why)


def check_stream(summary: dict, url: str) -> Check:
    """The LCM probe stream flowed: fail when nothing was heard, warn above 1 % lost."""
    if summary["received"] == 0:
        why = f"no probe message heard on {url} ({summary['sent']} sent): LCM multicast does not flow on this host"
        return Check("lcm_stream", FAIL, why)
    lat = summary["latency_us"]
    text = (
        f"{summary['received']} of {summary['sent']} probe messages heard at {PROBE_HZ:g} Hz, {summary['lost']}"
        f" lost; transit p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us, max {lat['max']:.0f} us; longest gap"
        f" {summary['gap_ms']['max']:.2f} ms"
    )
    if summary["lost"] > 0.01 * max(summary["sent"], 1):
        return Check("lcm_stream", WARN, text)
    return Check("lcm_stream", OK, text)


def supervisor_limits(config_path: Path | str) -> tuple[float, float, float]:
    """(oa_timeout_ms, step_gap_max_ms, control period ms) of a config, by the engine's own loader."""
    from retherm import _core

    c = _core.LoadEngineConfigFile(str(config_path))
    return c.supervisor.oa_timeout_ms, c.supervisor.step_gap_max_ms, c.ts_s * 1e3


def run_check(
    url: str,
    config_path: Path | str,
    seconds: int = 60,
    shot_ms: float = 200.0,
    max_fault_share: float = 0.01,
    priority: int = CONTROL_PRIORITY,
    cyclictest: str | None = None,
    progress: bool = True,
) -> dict:
    """Every check, the measurement, the projection and the verdict, as one JSON-able dict.

    `cyclictest` None: not measured (the check ``cyclictest`` fails). Raises ValueError for a URL the
    transport refuses, and what the config loader raises for a config it refuses."""
    oa_ms, gap_ms, period_ms = supervisor_limits(config_path)
    checks = static_checks(url, "/", priority)
    m = measure(seconds, url, cyclictest, priority, progress)
    stream = m["stream"].summary()
    if m["probe_error"]:
        stream["error"] = m["probe_error"]
    checks += [check_cyclictest_run(m, seconds, priority), check_stream(stream, url)]
    projection = project(m["stream"].gaps(), m["spikes"], m["window"], oa_ms, gap_ms, period_ms, shot_ms)
    ct = m["cyclictest"]
    measurements = {
        "seconds": seconds,
        "lcm_url": url,
        "lcm_stream": stream,
        "cyclictest": None
        if ct is None
        else {
            "threads": len(ct.total),
            "priority": priority,
            "interval_us": INTERVAL_US,
            "wakeups": ct.samples,
            "max_us_per_cpu": ct.max_us,
            "avg_us_per_cpu": ct.avg_us,
            "latency_us": {k: ct.quantile(q) for k, q in _QS} | {"max": max(ct.max_us, default=math.nan)},
            "later_than_oa_timeout": ct.later_than(oa_ms * 1e3),
            "overflows": sum(ct.overflows),
            f"spikes_over_{SPIKE_US}_us": len(m["spikes"]),
        },
    }
    return {
        "host": {"kernel": os.uname().release, "uname_v": os.uname().version, "cpus": os.cpu_count()},
        "config": str(config_path),
        "checks": [asdict(c) for c in checks],
        "measurements": measurements,
        "projection": projection,
        "verdict": verdict(checks, projection, max_fault_share) | {"max_fault_share": max_fault_share},
    }
