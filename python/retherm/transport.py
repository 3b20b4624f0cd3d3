"""LCM transport of retherm: the channel names, the URL policy, and a client
that talks to a running engine.

The policy is the engine's: LCM over UDP multicast on a 239.255.x.y group with
``ttl=0`` (nothing leaves this host); ``memq://`` is allowed only inside one
process (tests).
"""

from __future__ import annotations

import math
import random
import re
import select
import socket
import time
from collections import deque
from dataclasses import dataclass, field

import lcm

from retherm.aom_command_t import aom_command_t
from retherm.engine_command_t import engine_command_t
from retherm.engine_status_t import engine_status_t
from retherm.plant_truth_t import plant_truth_t
from retherm.shot_request_t import shot_request_t
from retherm.shot_result_t import shot_result_t

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"

OA_SAMPLE = "RETHERM_OA_SAMPLE"
AOM_COMMAND = "RETHERM_AOM_COMMAND"
SHOT_REQUEST = "RETHERM_SHOT_REQUEST"
SHOT_RESULT = "RETHERM_SHOT_RESULT"
ENGINE_STATUS = "RETHERM_ENGINE_STATUS"
ENGINE_COMMAND = "RETHERM_ENGINE_COMMAND"
#: the running shot's trace rows, in batches (engine_telemetry_t), ~50 Hz
ENGINE_TELEMETRY = "RETHERM_ENGINE_TELEMETRY"
#: a campaign's progress (campaign_progress_t), published by retherm.campaign over LCM
CAMPAIGN_PROGRESS = "RETHERM_CAMPAIGN_PROGRESS"
#: the laser bridge's report of each AOM command it applied (laser_monitor_t): the engine's dead time
LASER_MONITOR = "RETHERM_LASER_MONITOR"
#: the treatment laser's interlocks (interlock_t: key, E-stop, foot switch), >= 100 Hz, from the bridge
INTERLOCK = "RETHERM_INTERLOCK"
#: the simulated site's true state (plant_truth_t), 1 kHz, published by retherm-plant --publish-truth only
PLANT_TRUTH = "RETHERM_PLANT_TRUTH"
#: The socket receive buffer a listener asks for (LCM's recv_buf_size; the kernel caps it at net.core.rmem_max,
#: deploy/sysctl.d/60-retherm.conf): the kernel's default 208 KiB holds ~0.1 s of this bus, and a listener the
#: loop's real-time threads held off for longer lost what came meanwhile - lcm-logger a shot's result from a
#: recording, EngineClient the result of a shot that two probes faulted while both flooded the bus (CI under
#: ThreadSanitizer: 7 of 12 runs; 0 of 6 with this buffer).
RECV_BUF_BYTES = 4 * 1024 * 1024


def with_recv_buf(url: str, size: int = RECV_BUF_BYTES) -> str:
    """`url` with LCM's recv_buf_size option for a udpm listener (unchanged when it names one, or not udpm)."""
    if not url.startswith("udpm://") or "recv_buf_size=" in url:
        return url
    return url + ("&" if "?" in url else "?") + f"recv_buf_size={size}"


#: EngineClient.truth_rows keeps this many reports (a minute at 1 kHz)
TRUTH_ROWS_MAX = 60_000

#: the longest shot a config allows ([limits] irradiation_max_ms, at most 10 s): what a client
#: waits for on top of its timeout; a longer request is REJECTED by the engine at once
MAX_WAIT_SHOT_MS = 10000.0


def _names(cls, prefix: str, lower: bool = True) -> dict[int, str]:
    """value -> name of the generated message's constants PREFIX_*: the
    .lcm files are the one definition (e.g. FAULT_OA_TIMEOUT -> "oa_timeout")."""
    out = {}
    for key, value in vars(cls).items():
        if key.startswith(prefix) and isinstance(value, int):
            name = key[len(prefix) :]
            out[value] = name.lower() if lower else name
    return out


STATE_NAMES = _names(aom_command_t, "STATE_", lower=False)
OUTCOME_NAMES = _names(shot_result_t, "OUTCOME_", lower=False)
CONTROLLER_NAMES = _names(shot_result_t, "CONTROLLER_")
FAULT_NAMES = _names(engine_status_t, "FAULT_")
READINESS_NAMES = _names(engine_status_t, "READINESS_", lower=False)


#: The faults a host stall causes on a healthy shot: the probe's samples held beyond the OA timeout
#: (``oa_timeout``), or the control thread held beyond the step-gap limit (``deadline``). The engine rightly
#: stops such a shot with the laser off; a campaign may treat the site again (:func:`shot_with_repeats`). Any
#: other fault of a healthy shot is a defect.
HOST_STALL_FAULTS = ("oa_timeout", "deadline")


def is_host_stall_fault(result) -> bool:
    """Whether a shot's result (:class:`ShotOutcome`) is a FAULT that a host stall causes
    (:data:`HOST_STALL_FAULTS`)."""
    return result is not None and result.outcome == "FAULT" and result.fault in HOST_STALL_FAULTS


def loop_timing_dict(t) -> dict:
    """The fields of a ``loop_timing_t`` (engine status or shot result) as a dict."""
    return {name: getattr(t, name) for name in t.__slots__}


#: the same for a ``dead_time_t`` (the loop's dead time, us, and what the model-based controller planned with)
dead_time_dict = loop_timing_dict


def status_dict(s: engine_status_t) -> dict:
    """An ``engine_status_t`` as flat plain values with its names (state, fault): the one translation the
    console, the campaign and the tools share. Latencies and dead times are us and may be NaN (none yet)."""
    return {
        "utime": s.utime,
        "state": STATE_NAMES.get(s.state, str(s.state)),
        "shot_id": s.shot_id,
        "fault": FAULT_NAMES.get(s.fault, str(s.fault)),
        "fault_reason": s.fault_reason,
        "realtime": bool(s.realtime),
        "latency_p50_us": float(s.latency_p50_us),
        "latency_p99_us": float(s.latency_p99_us),
        "latency_max_us": float(s.latency_max_us),
        "missed_periods": s.overruns,
        "cycles": s.cycles,
        "oa_samples": s.oa_samples,
        "oa_lost": s.oa_lost,
        "oa_duplicates": s.oa_duplicates,
        "oa_rejected": s.oa_rejected,
        "foreign_commands": s.foreign_commands,
        "undecodable": s.undecodable,
        "source_id": s.source_id,
        "dead_time_mean_us": float(s.dead_time.mean_us),
        "dead_time_p99_us": float(s.dead_time.p99_us),
        "interlock_required": bool(s.interlock_required),
        "readiness": READINESS_NAMES.get(s.readiness, str(s.readiness)),
        "key_on": bool(s.key_on),
        "key_armed": bool(s.key_armed),
        "estop_released": bool(s.estop_released),
        "foot_switch": bool(s.foot_switch),
        "interlock_age_ms": float(s.interlock_age_ms),
    }


class TransportError(RuntimeError):
    """The engine could not be reached or did not answer in time."""


def decode_exactly(cls, data: bytes):
    """``cls.decode(data)`` if `data` is exactly one such message, else None.

    As the engine judges its input: a wrong type, a truncated message and one
    with trailing bytes are all undecodable (the generated decoders raise
    ValueError, struct.error, UnicodeDecodeError, MemoryError...; this never
    raises).
    """
    try:
        m = cls.decode(data)
        if len(m.encode()) != len(data):
            return None
        return m
    except Exception:  # noqa: BLE001 - a foreign or corrupt message: the caller counts it
        return None


#: where :func:`free_lcm_url` draws its ports: below Linux's default ephemeral range (32768-60999), where every
#: LCM publisher's unbound send socket takes its port (a receiver bound there fails: "bind: Address already in
#: use", an engine that never heard a thing; CI, 2026-12-25, a random port of 20000-60000 drawn on one in use)
FREE_PORT_RANGE = (20000, 32767)


def _ephemeral_range() -> tuple[int, int]:
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            lo, hi = (int(v) for v in f.read().split())
        return lo, hi
    except (OSError, ValueError):
        return 32768, 60999


def free_lcm_url(group: str = "239.255.76.68") -> str:
    """A udpm URL (ttl=0, never leaves the host) on `group` and a random port that no socket of this host
    holds now and that the kernel does not hand out as an ephemeral port: one owner for the tests', the
    campaign's, the demo's and the benchmarks' private transports."""
    lo_eph, hi_eph = _ephemeral_range()
    rng = random.SystemRandom()
    for _ in range(200):
        port = rng.randint(*FREE_PORT_RANGE)
        if lo_eph <= port <= hi_eph:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as LCM binds its receive socket
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                continue  # held by a socket that does not share it
        return check_lcm_url(f"udpm://{group}:{port}?ttl=0")
    raise TransportError(f"no free UDP port in {FREE_PORT_RANGE} outside the ephemeral range {lo_eph}-{hi_eph}")


def check_lcm_url(url: str, allow_memq: bool = False) -> str:
    """Return `url` if the project's transport policy allows it.

    The rule of the engine and the plant (cpp/apps/lcm_url.h), with the same
    messages: ``udpm://239.255.X.Y:PORT?...ttl=0...`` in printable ASCII,
    numbers in plain decimal (LCM reads a leading 0 as octal), options split
    as LCM splits them (on '&' and ','), no option repeated (LCM keeps the
    last, so "ttl=0&ttl=1" would send with ttl 1) and every ttl exactly 0.
    ``memq://`` only when `allow_memq` (a queue inside this process).
    tests/data/lcm_urls.txt lists the URLs both implementations are tested on.

    Raises
    ------
    ValueError
        If the policy refuses `url`, saying why.
    """
    if allow_memq and url == "memq://":
        return url
    quoted = f"LCM URL '{url}'"
    if any(not "!" <= ch <= "~" for ch in url):
        raise ValueError(f"{quoted} is not allowed: it contains a space, a control character or a non-ASCII character")
    # [0-9], not \d: Python's \d also matches other scripts' digits, which int() reads.
    m = re.fullmatch(r"udpm://239\.255\.([0-9]{1,3})\.([0-9]{1,3}):([0-9]{1,5})\?(.*)", url)
    if not m:
        raise ValueError(
            f"{quoted} is not allowed: must be udpm://239.255.X.Y:PORT?ttl=0 (multicast that stays on this host)"
        )
    if any(len(g) > 1 and g[0] == "0" for g in m.groups()[:3]):
        raise ValueError(
            f"{quoted} has an invalid group address or port: numbers must be decimal without leading zeros"
        )
    a, b, port, opts = int(m[1]), int(m[2]), int(m[3]), m[4]
    if a > 255 or b > 255 or not 0 < port < 65536:
        raise ValueError(f"{quoted} has an invalid group address or port")
    ttl_seen = False
    keys: list[str] = []
    for kv in re.split(r"[&,]", opts):
        if not kv:
            continue
        key, _, value = kv.partition("=")
        if key in keys:
            raise ValueError(f"{quoted} repeats the option '{key}' (LCM would keep the last)")
        keys.append(key)
        if key == "ttl":
            if value != "0":
                raise ValueError(f"{quoted} must set ttl=0 so that no packet leaves this host")
            ttl_seen = True
    if not ttl_seen:
        raise ValueError(f"{quoted} must set ttl=0 so that no packet leaves this host")
    return url


@dataclass
class ShotOutcome:
    """A shot result as received: metrics, fault and the 1 kHz trace."""

    shot_id: int
    outcome: str
    aim_c: float
    t_rise_ms: float
    overshoot_pct: float
    t_ratio_pct: float
    peak_temperature_c: float
    peak_power_mw: float
    energy_mj: float
    fault: str
    reason: str
    trace: dict = field(default_factory=dict)
    timing: dict = field(default_factory=dict)  # loop_timing_t of the shot: how its steps met the probe
    dead_time: dict = field(default_factory=dict)  # dead_time_t: the loop's dead time, what the plan assumed
    utime: int = 0  # the end of the shot (rejection: its receipt), us on the engine's CLOCK_MONOTONIC
    controller: str = "pid"  # which controller ran: pid, model_based, model_based_then_pid, pid_dead_time
    controller_reason: str = ""
    fallback_ms: float = math.nan  # when the PID took over (NaN: it did not)
    estimated_tau_ms: float = math.nan
    estimated_kappa_c_per_mw: float = math.nan
    dose: float = 0.0  # the thermal dose Omega of the measured temperature from loop start to the end
    dose_target: float = 0.0  # the request's (0: none)
    dose_reached: bool = False  # whether the target ended the irradiation
    t_dose_ms: float = math.nan  # when, ms from loop start
    dose_rel_sd: float = math.nan  # the dose's relative sd from the calibration's standard error

    @classmethod
    def from_message(cls, m: shot_result_t) -> ShotOutcome:
        import numpy as np

        return cls(
            shot_id=m.shot_id,
            outcome=OUTCOME_NAMES.get(m.outcome, str(m.outcome)),
            aim_c=m.aim_c,
            t_rise_ms=m.t_rise_ms,
            overshoot_pct=m.overshoot_pct,
            t_ratio_pct=m.t_ratio_pct,
            peak_temperature_c=m.peak_temperature_c,
            peak_power_mw=m.peak_power_mw,
            energy_mj=m.energy_mj,
            fault=FAULT_NAMES.get(m.fault, str(m.fault)),
            reason=m.reason,
            trace={
                "t_ms": np.asarray(m.t_ms, dtype=float),
                "temperature_c": np.asarray(m.temperature_c, dtype=float),
                "reference_c": np.asarray(m.reference_c, dtype=float),
                "power_mw": np.asarray(m.power_mw, dtype=float),
                "state": np.asarray(m.state, dtype=int),
                "dose": np.asarray(m.omega, dtype=float),
            },
            timing=loop_timing_dict(m.timing),
            dead_time=dead_time_dict(m.dead_time),
            utime=m.utime,
            controller=CONTROLLER_NAMES.get(m.controller_used, str(m.controller_used)),
            controller_reason=m.controller_reason,
            fallback_ms=m.fallback_ms,
            estimated_tau_ms=m.estimated_tau_ms,
            estimated_kappa_c_per_mw=m.estimated_kappa_c_per_mw,
            dose=m.dose,
            dose_target=m.dose_target,
            dose_reached=bool(m.dose_reached),
            t_dose_ms=m.t_dose_ms,
            dose_rel_sd=m.dose_rel_sd,
        )


class EngineClient:
    """Talks to a running engine over LCM: status, shots, operator commands."""

    def __init__(self, url: str = DEFAULT_LCM_URL):
        self.url = check_lcm_url(url, allow_memq=True)
        self.lc = lcm.LCM(with_recv_buf(self.url))
        self._results: dict[int, shot_result_t] = {}
        self._waiting: set[int] = set()  # shot ids whose results we keep
        self.status: engine_status_t | None = None
        self.max_power_mw = 0.0  # of every AOM command heard, whoever sent it
        self.max_power_by_source: dict[int, float] = {}  # per engine source_id
        self.nonfinite_power = False
        self.aom_commands = 0
        self.last_aom: aom_command_t | None = None  # the last AOM command heard
        self.undecodable = 0
        self.truth: plant_truth_t | None = None  # the simulated plant's last true state (RETHERM_PLANT_TRUTH)
        self.truth_max_c = -math.inf  # the highest true temperature since truth_reset(), exact
        # the truth reports since truth_reset() as (utime_us, temperature_c, power_mw), the newest TRUTH_ROWS_MAX
        self.truth_rows: deque = deque(maxlen=TRUTH_ROWS_MAX)
        self._subscriptions = [
            self.lc.subscribe(SHOT_RESULT, self._on_result),
            self.lc.subscribe(ENGINE_STATUS, self._on_status),
            self.lc.subscribe(AOM_COMMAND, self._on_aom),
            self.lc.subscribe(PLANT_TRUTH, self._on_truth),
        ]

    def close(self) -> None:
        """Stop listening: unsubscribe and release the LCM instance (its socket and thread)."""
        for sub in self._subscriptions:
            try:
                self.lc.unsubscribe(sub)
            except Exception:  # noqa: BLE001 - already gone
                pass
        self._subscriptions = []
        self.lc = None

    def __enter__(self) -> EngineClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _decode(self, cls, data):
        m = decode_exactly(cls, data)
        if m is None:  # a foreign or corrupt message on our channel: count it, go on
            self.undecodable += 1
        return m

    def _on_result(self, _channel, data):
        m = self._decode(shot_result_t, data)
        if m is not None and m.shot_id in self._waiting:
            self._results[m.shot_id] = m

    def _on_status(self, _channel, data):
        m = self._decode(engine_status_t, data)
        if m is not None:
            self.status = m

    def _on_truth(self, _channel, data):
        m = self._decode(plant_truth_t, data)
        if m is None:
            return
        self.truth = m
        self.truth_max_c = max(self.truth_max_c, m.max_temperature_c)
        self.truth_rows.append((m.utime, m.temperature_c, m.power_mw))

    def truth_reset(self) -> None:
        """Start a new exact peak of the true temperature (see :attr:`truth_max_c`) and a new record of the
        truth reports (:attr:`truth_rows`)."""
        self.truth_max_c = -math.inf
        self.truth_rows.clear()

    def _on_aom(self, _channel, data):
        m = self._decode(aom_command_t, data)
        if m is None:
            return
        self.aom_commands += 1
        self.last_aom = m
        if not math.isfinite(m.power_mw):
            self.nonfinite_power = True
        self.max_power_mw = max(self.max_power_mw, m.power_mw)
        self.max_power_by_source[m.source_id] = max(self.max_power_by_source.get(m.source_id, 0.0), m.power_mw)

    def spin(self, seconds: float) -> None:
        """Handle incoming messages for `seconds`."""
        end = time.monotonic() + seconds
        fd = self.lc.fileno()
        while (left := end - time.monotonic()) > 0:
            r, _, _ = select.select([fd], [], [], min(left, 0.05))
            if r:
                self.lc.handle()

    def wait_for_status(self, timeout_s: float = 5.0) -> engine_status_t:
        """Wait until the engine's status arrives (the engine is up)."""
        self.status = None
        end = time.monotonic() + timeout_s
        while self.status is None and time.monotonic() < end:
            self.spin(0.05)
        if self.status is None:
            raise TransportError(f"no engine status on {ENGINE_STATUS} within {timeout_s} s at {self.url}")
        return self.status

    def command(self, command: int) -> None:
        m = engine_command_t()
        m.utime = int(time.time() * 1e6)
        m.command = command
        self.lc.publish(ENGINE_COMMAND, m.encode())

    def reset(self) -> None:
        """Clear a latched fault (or a finished shot)."""
        self.command(engine_command_t.COMMAND_RESET)

    def abort(self) -> None:
        """Abort an active shot: laser off, latched fault."""
        self.command(engine_command_t.COMMAND_ABORT)

    def request_shot(
        self,
        aim_c: float,
        duration_ms: float = 100.0,
        max_irradiation_ms: float = 0.0,
        start_temperature_c: float = 0.0,
        shot_id: int | None = None,
        dose_target: float = 0.0,
    ) -> int:
        """Request a shot and return its id at once; see :meth:`wait_result`. With `dose_target` > 0 the
        irradiation ends at that thermal dose or at `max_irradiation_ms`."""
        req = shot_request_t()
        req.utime = int(time.time() * 1e6)
        req.shot_id = shot_id if shot_id is not None else int(time.time() * 1e3) % (1 << 40) + 1
        if not -(1 << 63) <= req.shot_id < (1 << 63):  # the engine judges the value; the wire holds an int64
            raise ValueError(f"shot_id = {req.shot_id} does not fit the message's int64")
        req.aim_c = float(aim_c)
        req.duration_ms = float(duration_ms)
        req.max_irradiation_ms = float(max_irradiation_ms)
        req.start_temperature_c = float(start_temperature_c)
        req.dose_target = float(dose_target)
        self._results.pop(req.shot_id, None)
        self._waiting.add(req.shot_id)
        self.lc.publish(SHOT_REQUEST, req.encode())
        return req.shot_id

    def wait_result(self, shot_id: int, timeout_s: float = 5.0):
        """The raw ``shot_result_t`` of a requested shot, or None after `timeout_s`."""
        end = time.monotonic() + timeout_s
        while shot_id not in self._results and time.monotonic() < end:
            self.spin(0.02)
        return self._results.get(shot_id)

    def shot(
        self,
        aim_c: float,
        duration_ms: float = 100.0,
        max_irradiation_ms: float = 0.0,
        start_temperature_c: float = 0.0,
        shot_id: int | None = None,
        timeout_s: float = 5.0,
        dose_target: float = 0.0,
    ) -> ShotOutcome:
        """Request a shot and wait for its result."""
        sid = self.request_shot(aim_c, duration_ms, max_irradiation_ms, start_temperature_c, shot_id, dose_target)
        # The shot's own time on top of the timeout (a dose-guided one's: up to its cap, or the longest); a duration
        # the engine will refuse (non-finite, negative, beyond any irradiation cap) adds nothing: its REJECTED
        # comes at once.
        planned = duration_ms
        if dose_target and dose_target > 0:
            planned = max_irradiation_ms if 0 < max_irradiation_ms <= MAX_WAIT_SHOT_MS else MAX_WAIT_SHOT_MS
        shot_s = planned * 1e-3 if math.isfinite(planned) and 0.0 <= planned <= MAX_WAIT_SHOT_MS else 0.0
        m = self.wait_result(sid, timeout_s + shot_s + 0.01)
        self.forget(sid)
        if m is None:
            raise TransportError(
                f"no result for shot {sid} within {timeout_s} s: is retherm-engine running on {self.url}?"
            )
        return ShotOutcome.from_message(m)

    def result(self, shot_id: int):
        """The raw result of an expected shot, if it has arrived."""
        return self._results.get(shot_id)

    def forget(self, shot_id: int) -> None:
        """Stop expecting the result of `shot_id` (and drop it if it arrived):
        a long-running client that requests shots without :meth:`shot` calls
        this once it has handled the result."""
        self._waiting.discard(shot_id)
        self._results.pop(shot_id, None)


def shot_with_repeats(
    client: EngineClient,
    aim_c: float,
    duration_ms: float,
    shot_id: int,
    attempts: int,
    cool_s: float = 0.5,
    before=None,
    results: list | None = None,
    **request,
) -> list[ShotOutcome]:
    """A shot, treated again while a host stall faults it (:func:`is_host_stall_fault`), at most `attempts`
    times, attempt k with shot id `shot_id` + k. Before a repeat the site's heat decays for `cool_s` and the
    engine is RESET; `before()` runs before every attempt (e.g. wait until the plant is ready). `request`
    goes to :meth:`EngineClient.shot`.

    Returns every attempt's result in order, the last one the shot's (not a host stall's, unless every
    attempt was); `results`, if given, is filled as they come, so that a caller still has them when an
    attempt raises :class:`TransportError`."""
    results = [] if results is None else results
    for k in range(attempts):
        if results:
            client.spin(cool_s)
            client.reset()
        if before is not None:
            before()
        results.append(client.shot(aim_c, duration_ms, shot_id=shot_id + k, **request))
        if not is_host_stall_fault(results[-1]):
            break
    return results
