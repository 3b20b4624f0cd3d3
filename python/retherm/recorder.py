"""Record the traffic between engine and plant (OA samples, AOM commands,
shot results, the engine's telemetry, the operator's commands) in a
background thread, with the senders' own time stamps, to measure from
outside what the processes did: when the last OA sample was published,
when the laser was commanded off, whether anything was emitted after a
fault.

All engine and plant time stamps are CLOCK_MONOTONIC microseconds of this
host, so times from the two processes compare directly.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import lcm

from retherm.aom_command_t import aom_command_t
from retherm.engine_command_t import engine_command_t
from retherm.engine_telemetry_t import engine_telemetry_t
from retherm.interlock_t import interlock_t
from retherm.oa_sample_t import oa_sample_t
from retherm.plant_truth_t import plant_truth_t
from retherm.shot_result_t import shot_result_t
from retherm.transport import (
    AOM_COMMAND,
    ENGINE_COMMAND,
    ENGINE_TELEMETRY,
    INTERLOCK,
    OA_SAMPLE,
    PLANT_TRUTH,
    SHOT_RESULT,
    check_lcm_url,
    with_recv_buf,
)

STATE_FAULT = aom_command_t.STATE_FAULT


@dataclass
class Traffic:
    """What was heard: (utime_us, seq, amplitude, pulse_energy_uj) per OA
    sample; (utime_us, seq, source_id, power_mw, state) per AOM command;
    shot results as decoded messages, and when each arrived
    (``result_arrivals``: (time.monotonic() s, shot_id)); the engine's
    telemetry batches as (time.monotonic() s at arrival, decoded message); the operator's engine commands
    (ABORT, RESET) as (CLOCK_MONOTONIC us at arrival, command): their own stamp is wall-clock time; the
    bridge's interlock messages as (utime_us, seq, key_on, estop_released, foot_switch); the simulated plant's
    true state (retherm-plant --publish-truth) as (utime_us, temperature_c, max_temperature_c, power_mw)."""

    oa: list = field(default_factory=list)
    aom: list = field(default_factory=list)
    results: list = field(default_factory=list)
    undecodable: int = 0
    result_arrivals: list = field(default_factory=list)
    telemetry: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    interlock: list = field(default_factory=list)
    truth: list = field(default_factory=list)


class TrafficRecorder:
    """Listens on `url` until :meth:`stop`; use as a context manager."""

    def __init__(self, url: str):
        self.url = check_lcm_url(url)
        self.traffic = Traffic()
        self._lc = lcm.LCM(with_recv_buf(self.url))
        self._lc.subscribe(OA_SAMPLE, self._on_oa)
        self._lc.subscribe(AOM_COMMAND, self._on_aom)
        self._lc.subscribe(SHOT_RESULT, self._on_result)
        self._lc.subscribe(ENGINE_TELEMETRY, self._on_telemetry)
        self._lc.subscribe(ENGINE_COMMAND, self._on_command)
        self._lc.subscribe(INTERLOCK, self._on_interlock)
        self._lc.subscribe(PLANT_TRUTH, self._on_truth)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="traffic-recorder", daemon=True)
        self._lock = threading.Lock()

    def __enter__(self) -> TrafficRecorder:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._lc.handle_timeout(50)

    def _decode(self, cls, data):
        try:
            return cls.decode(data)
        except Exception:  # noqa: BLE001 - foreign or corrupt traffic is counted, not fatal
            self.traffic.undecodable += 1
            return None

    def _on_oa(self, _channel, data):
        m = self._decode(oa_sample_t, data)
        if m is not None:
            with self._lock:
                self.traffic.oa.append((m.utime, m.seq, m.amplitude, m.pulse_energy_uj))

    def _on_aom(self, _channel, data):
        m = self._decode(aom_command_t, data)
        if m is not None:
            with self._lock:
                self.traffic.aom.append((m.utime, m.seq, m.source_id, m.power_mw, m.state))

    def _on_result(self, _channel, data):
        m = self._decode(shot_result_t, data)
        if m is not None:
            with self._lock:
                self.traffic.results.append(m)
                self.traffic.result_arrivals.append((time.monotonic(), m.shot_id))

    def _on_telemetry(self, _channel, data):
        m = self._decode(engine_telemetry_t, data)
        if m is not None:
            with self._lock:
                self.traffic.telemetry.append((time.monotonic(), m))

    def _on_command(self, _channel, data):
        m = self._decode(engine_command_t, data)
        if m is not None:
            with self._lock:
                self.traffic.commands.append((int(time.monotonic() * 1e6), m.command))

    def _on_interlock(self, _channel, data):
        m = self._decode(interlock_t, data)
        if m is not None:
            with self._lock:
                self.traffic.interlock.append(
                    (m.utime, m.seq, bool(m.key_on), bool(m.estop_released), bool(m.foot_switch))
                )

    def _on_truth(self, _channel, data):
        m = self._decode(plant_truth_t, data)
        if m is not None:
            with self._lock:
                self.traffic.truth.append((m.utime, m.temperature_c, m.max_temperature_c, m.power_mw))

    def clear(self) -> None:
        """Forget what was heard so far (one recorder can serve many runs:
        pylcm has no close(), so LCM instances are better reused)."""
        with self._lock:
            self.traffic = Traffic()

    def snapshot(self) -> Traffic:
        """A copy of what was heard so far."""
        with self._lock:
            t = self.traffic
            return Traffic(
                list(t.oa),
                list(t.aom),
                list(t.results),
                t.undecodable,
                list(t.result_arrivals),
                list(t.telemetry),
                list(t.commands),
                list(t.interlock),
                list(t.truth),
            )


def first_off_after(traffic: Traffic, t_us: int, source_id: int | None = None):
    """The first AOM command in state FAULT with 0 mW stamped at or after
    `t_us` (of `source_id` if given), or None."""
    for utime, _, src, power, state in traffic.aom:
        if utime >= t_us and state == STATE_FAULT and power == 0.0 and (source_id is None or src == source_id):
            return utime
    return None


def last_oa_before(traffic: Traffic, t_us: int):
    """The time stamp of the last OA sample published before `t_us`, or None."""
    before = [u for u, *_ in traffic.oa if u < t_us]
    return max(before) if before else None


def emitted_after(traffic: Traffic, t_us: int, source_id: int | None = None) -> float:
    """The highest power commanded after `t_us` (0.0 if none)."""
    return max(
        (p for u, _, src, p, _ in traffic.aom if u > t_us and (source_id is None or src == source_id)), default=0.0
    )
