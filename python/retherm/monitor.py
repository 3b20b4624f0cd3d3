"""Watch the engine over LCM: every status change and every shot result as it
arrives, and each shot's 1 kHz trace written as CSV.

The monitor only listens (it sends nothing), so a log replayed with
``lcm-logplayer`` reads exactly as the engine did live. Used by
``tools/monitor.py``.
"""

from __future__ import annotations

import math
import select
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, TextIO

import lcm

from retherm.aom_command_t import aom_command_t
from retherm.engine_status_t import engine_status_t
from retherm.shot_result_t import shot_result_t
from retherm.trace_io import write_trace_csv
from retherm.transport import (
    ENGINE_STATUS,
    FAULT_NAMES,
    READINESS_NAMES,
    SHOT_RESULT,
    STATE_NAMES,
    ShotOutcome,
    decode_exactly,
)

__all__ = ["Monitor", "MonitorSummary", "format_interlock", "format_result", "format_status", "trace_path"]


def _f(v: float, unit: str, digits: int = 2) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}f} {unit}"


def format_status(m: engine_status_t) -> str:
    """One line for an engine status: its state, shot and latched fault."""
    text = f"engine {m.source_id}: {STATE_NAMES.get(m.state, str(m.state))}"
    parts = []
    if m.shot_id and m.state != aom_command_t.STATE_IDLE:  # when idle, shot_id is the last shot's
        parts.append(f"shot {m.shot_id}")
    if m.fault:
        parts.append(f"{FAULT_NAMES.get(m.fault, str(m.fault))}: {m.fault_reason}")
    if m.interlock_required:
        parts.append(format_interlock(m))
    return text + (f" ({'; '.join(parts)})" if parts else "")


def format_interlock(m: engine_status_t) -> str:
    """The interlocks of a status in words: READY/STANDBY and each switch."""
    if m.interlock_age_ms < 0:
        return "STANDBY: no interlock message"
    key = "armed" if m.key_armed else "on" if m.key_on else "off"
    return (
        f"{READINESS_NAMES.get(m.readiness, str(m.readiness))}: key {key}"
        f", E-stop {'released' if m.estop_released else 'PRESSED'}, foot switch {'pressed' if m.foot_switch else 'up'}"
        f", interlock message {m.interlock_age_ms:.0f} ms old"
    )


def format_result(out: ShotOutcome) -> str:
    """One line for a shot result: outcome, t_rise, M, T_ratio, peak power, fault reason."""
    if out.outcome == "REJECTED":
        return f"shot {out.shot_id} REJECTED: {out.reason}"
    text = (
        f"shot {out.shot_id} {out.outcome}: t_rise {_f(out.t_rise_ms, 'ms')}, M {_f(out.overshoot_pct, '%')},"
        f" T_ratio {_f(out.t_ratio_pct, '%')}, peak power {_f(out.peak_power_mw, 'mW')}, {out.controller}"
    )
    if out.outcome == "STOPPED":
        text += f"; stopped by the {out.reason}"
    elif out.outcome != "DONE":
        text += f"; fault {out.fault}: {out.reason}"
    elif out.reason:  # e.g. "trace truncated"
        text += f"; {out.reason}"
    return text


def trace_path(out_dir: Path, shot_id: int) -> Path:
    """``shot-<id>.csv`` in `out_dir`, or ``shot-<id>-<k>.csv`` with the
    smallest free k >= 2: a recording is never overwritten."""
    path = out_dir / f"shot-{shot_id}.csv"
    k = 2
    while path.exists():
        path = out_dir / f"shot-{shot_id}-{k}.csv"
        k += 1
    return path


@dataclass
class MonitorSummary:
    """What a :meth:`Monitor.run` saw."""

    shots: list[ShotOutcome] = field(default_factory=list)
    status_changes: int = 0
    undecodable: int = 0
    traces: list[Path] = field(default_factory=list)
    write_error: str = ""  # why a trace could not be written (the run stopped there)
    elapsed_s: float = 0.0

    @property
    def all_done(self) -> bool:
        return all(s.outcome == "DONE" for s in self.shots)

    def line(self) -> str:
        by = {}
        for s in self.shots:
            by[s.outcome] = by.get(s.outcome, 0) + 1
        outcomes = ", ".join(f"{v} {k}" for k, v in sorted(by.items()))
        return (
            f"{len(self.shots)} shot results"
            + (f" ({outcomes})" if outcomes else "")
            + f", {self.status_changes} status changes, {len(self.traces)} traces written,"
            f" {self.undecodable} undecodable messages in {self.elapsed_s:.1f} s"
        )


class Monitor:
    """Prints what the engine publishes on `lc`, writes traces to `out_dir`.

    Parameters
    ----------
    lc : lcm.LCM
        The LCM instance to listen on (pylcm cannot close one: reuse it).
    out_dir : Path, optional
        Where each shot's trace goes (:func:`trace_path`); a rejected shot has none.
    stream : text stream, default sys.stdout
    clock : callable, default time.time
        Wall-clock seconds for the time stamp of each line.
    """

    def __init__(
        self,
        lc: lcm.LCM,
        out_dir: Path | None = None,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.time,
    ):
        self.lc = lc
        self.out_dir = Path(out_dir) if out_dir else None
        self.stream = stream if stream is not None else sys.stdout
        self.clock = clock
        self.summary = MonitorSummary()
        self._last_status: dict[int, tuple] = {}  # per engine (source_id)
        self._subs = [lc.subscribe(ENGINE_STATUS, self._on_status), lc.subscribe(SHOT_RESULT, self._on_result)]

    def close(self) -> None:
        """Stop listening (the LCM instance stays usable)."""
        for s in self._subs:
            self.lc.unsubscribe(s)
        self._subs = []

    def _print(self, text: str) -> None:
        t = self.clock()
        stamp = time.strftime("%H:%M:%S", time.localtime(t)) + f".{int(t * 1e3) % 1000:03d}"
        print(f"{stamp} {text}", file=self.stream, flush=True)

    def _on_status(self, _channel, data) -> None:
        m = decode_exactly(engine_status_t, data)
        if m is None:
            self.summary.undecodable += 1
            return
        key = (m.state, m.shot_id if m.state != aom_command_t.STATE_IDLE else 0, m.fault, m.fault_reason)
        if self._last_status.get(m.source_id) != key:
            self._last_status[m.source_id] = key
            self.summary.status_changes += 1
            self._print(format_status(m))

    def _on_result(self, _channel, data) -> None:
        m = decode_exactly(shot_result_t, data)
        if m is None:
            self.summary.undecodable += 1
            return
        out = ShotOutcome.from_message(m)
        self.summary.shots.append(out)
        self._print(format_result(out))
        if self.out_dir is None or out.outcome == "REJECTED" or not len(out.trace["t_ms"]):
            return
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            path = write_trace_csv(trace_path(self.out_dir, out.shot_id), out.trace)
        except OSError as exc:
            self.summary.write_error = f"cannot write the trace of shot {out.shot_id} to {self.out_dir}: {exc}"
            return
        self.summary.traces.append(path)
        self._print(f"  trace {path} ({len(out.trace['t_ms'])} rows)")

    def run(
        self, shots: int | None = None, timeout_s: float | None = None, should_stop: Callable[[], bool] = lambda: False
    ) -> MonitorSummary:
        """Handle messages until `shots` results have arrived, `timeout_s`
        has passed, a trace could not be written, or `should_stop()`."""
        start = time.monotonic()
        end = start + timeout_s if timeout_s is not None else math.inf
        fd = self.lc.fileno()
        try:
            while not should_stop() and not self.summary.write_error:
                if shots is not None and len(self.summary.shots) >= shots:
                    break
                left = end - time.monotonic()
                if left <= 0:
                    break
                r, _, _ = select.select([fd], [], [], min(left, 0.05))
                if r:
                    self.lc.handle()
        finally:
            self.summary.elapsed_s = time.monotonic() - start
        return self.summary
