"""Identification data from the engine's own logs (``lcm-logger`` files).

Every finished shot of a log becomes a :class:`~retherm.sysid.io.Dataset`:
the power the engine commanded and the temperature rise it measured, at
1 kHz from loop start, taken from the shot's ``shot_result_t`` trace on
``RETHERM_SHOT_RESULT``. The conventions are those of the shot-trace CSV
path of :func:`retherm.sysid.read_csv` (one rule, :func:`io.rise_over_start`):
the calibration rows (no temperature, laser off) are dropped, and the rise is
over the shot's start temperature, the temperature to which the OA scale was
calibrated, as read by the loop's first sample (the exact calibration
temperature is not in the result). A trace written by ``tools/shot.py`` or
``tools/monitor.py`` and read with ``read_csv`` gives the same data set, to
the trace's float32 precision (the CSV keeps 9 digits).

The trace is cross-checked against the AOM commands of the same shot in the
same log (``RETHERM_AOM_COMMAND``, one per control period, calibration and
the ending step included): aligned by their sequence numbers, every command's
power (as float32, the trace's precision) and state must equal the trace's
row. A shot whose commands disagree is not used (skipped as
``aom_mismatch``, with the first disagreeing row in the message); commands
the logger did not record are only counted.

A finished shot during which the probe, the transport or the loop stalled
(:func:`stall`: a step on an OA sample, or two steps, more than
:data:`STALL_LIMIT_MS` apart) is skipped as ``stalled``: its trace is not a
uniform 1 kHz record of what the site received (the laser bridge may even have
switched the laser off meanwhile). With the shipped limits (2 ms OA timeout,
5 ms step gap) most such shots fault; relaxed ones (the process tests' 20 ms
and 50 ms) let them finish.

Shots that did not finish (``FAULT``, ``REJECTED``) are skipped and counted
by reason (``fault:aborted``, ``rejected`` ...); events on the channels read
here that do not decode are counted per channel, and damaged stretches of a
log file (a truncated last event, bytes that are not an event) are skipped
and reported; neither stops the reading.

Examples
--------
>>> from retherm.sysid import lcmlog  # doctest: +SKIP
>>> res = lcmlog.read_logs(["run.lcmlog"])  # doctest: +SKIP
>>> res.datasets[0].name, res.skipped, res.undecodable  # doctest: +SKIP
('run.lcmlog:shot7', Counter({'fault:aborted': 1}), Counter())
>>> shots = lcmlog.read_shots(["run.lcmlog"])  # ShotOutcome records, no engine needed  # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import lcm
import numpy as np

from retherm.aom_command_t import aom_command_t
from retherm.oa_sample_t import oa_sample_t
from retherm.shot_result_t import shot_result_t
from retherm.transport import AOM_COMMAND, OA_SAMPLE, SHOT_RESULT, STATE_NAMES, ShotOutcome, decode_exactly

from .errors import DataFormatError
from .io import Dataset, rise_over_start

__all__ = [
    "AomCheck",
    "LogDamage",
    "LogReadResult",
    "LoggedShot",
    "PROBE_GAP_FRACTION",
    "STALL_LIMIT_MS",
    "dataset_from_trace",
    "probe_gap_ms",
    "read_logs",
    "read_shots",
    "stall",
]

_CALIBRATING = aom_command_t.STATE_CALIBRATING
_CONTROLLING = aom_command_t.STATE_CONTROLLING
_ACTIVE = (_CALIBRATING, _CONTROLLING)
_TERMINAL = (aom_command_t.STATE_DONE, aom_command_t.STATE_FAULT)
# A shot's last active command is published one period before the step that
# ends it, whose time stamp is the result's: 1 ms on the engine's clock is
# plenty to tell this shot's commands from a later shot's with the same id.
_RESULT_SLACK_US = 1000
_MAX_OFFSET_CANDIDATES = 64

#: A finished shot is not used when its loop ran on an OA sample older than
#: this, or two of its steps were further apart (ms): three control periods,
#: beyond the jitter of this VM's clean runs (up to 2.2 ms between steps and
#: 2.0 ms of sample age over the clean shots of eleven process-test
#: recordings), short of the stalls seen there (5.5 and 7.8 ms old samples; in
#: the first the laser bridge's 5 ms watchdog switched the laser off and BJ's
#: tau was 11 % off). Such a record has slipped and is not the uniform 1 kHz
#: record of what the site received.
STALL_LIMIT_MS = 3.0
# The probe's samples may stop for this share of the stall limit (2 ms of the 3): two control periods
# without a sample. Half of it (1.5 ms) skipped shots of a sanitizer build's plant with no host stall seen.
PROBE_GAP_FRACTION = 2.0 / 3.0


def dataset_from_trace(trace: dict, name: str, path: str = "", metadata: dict | None = None) -> Dataset:
    """A data set from an engine trace (``shot_result_t`` arrays or ``_core`` ``ShotRecord.trace``).

    Parameters
    ----------
    trace : dict
        Arrays ``t_ms`` (ms from loop start, negative while calibrating),
        ``temperature_c`` (measured, absolute; NaN while calibrating) and
        ``power_mw`` (commanded).
    name, path : str
        The data set's name and source file.
    metadata : dict, optional
        Stored as :attr:`Dataset.metadata`.

    Returns
    -------
    Dataset
        From loop start: the commanded power and the rise over the start
        temperature (see :func:`retherm.sysid.io.rise_over_start`).

    Raises
    ------
    DataFormatError
        A calibration row with the laser on, no sample from loop start on,
        a first sample that is not at loop start, non-uniform time.
    """
    t_ms = np.asarray(trace["t_ms"], dtype=float)
    temp = np.asarray(trace["temperature_c"], dtype=float)
    power = np.asarray(trace["power_mw"], dtype=float)
    if not t_ms.size == temp.size == power.size:
        raise DataFormatError(
            f"{name}: trace arrays of unequal length (t_ms {t_ms.size}, temperature_c {temp.size},"
            f" power_mw {power.size})"
        )
    k = 0  # the calibration rows: no temperature (the known start temperature), laser off
    while k < temp.size and np.isnan(temp[k]):
        if power[k] != 0.0:
            raise DataFormatError(f"{name}: trace row {k}: no temperature while the laser is on ({power[k]} mW)")
        k += 1
    u, y, t_s = power[k:], temp[k:], t_ms[k:] * 1e-3
    if u.size < 2:
        raise DataFormatError(f"{name}: only {u.size} sample(s) from loop start on (of {t_ms.size} trace rows)")
    if t_ms[k] != 0.0:
        raise DataFormatError(f"{name}: the first measured sample is at t = {t_ms[k]:g} ms, not at loop start (0 ms)")
    dt = np.diff(t_s)
    ts = float(np.median(dt))
    bad = np.flatnonzero(np.abs(dt - ts) > 0.01 * ts) if ts > 0 else np.arange(dt.size)
    if bad.size:
        raise DataFormatError(
            f"{name}: non-uniform trace time (step {ts:g} s expected, trace row {k + int(bad[0]) + 1} differs)"
        )
    rise = rise_over_start(name, u, y, calibrated=k > 0)
    return Dataset(name=name, power_mw=u, delta_t_c=rise, ts_s=ts, path=path, t_s=t_s, metadata=dict(metadata or {}))


@dataclass
class AomCheck:
    """How a shot's trace compares with its AOM commands in the same log.

    Attributes
    ----------
    status : str
        ``"agree"`` (every recorded command equals its trace row),
        ``"disagree"`` or ``"unchecked"`` (no command of the shot in the log).
    rows : int
        Trace rows.
    commands : int
        Rows whose command the log has.
    mismatched : int
        Rows whose command has another power (as float32) or state.
    max_power_diff_mw : float
        Largest ``|command - trace|`` power over the compared rows.
    max_step_interval_ms : float
        Longest time between the commands of two consecutive rows (their
        publication on the engine's clock; 1 ms when the loop kept time),
        NaN when no two consecutive rows have commands.
    max_step_interval_row : int
        The row that began it (-1: none).
    detail : str
        What disagrees (the first row), or why nothing was compared.
    """

    status: str
    rows: int
    commands: int = 0
    mismatched: int = 0
    max_power_diff_mw: float = 0.0
    max_step_interval_ms: float = math.nan
    max_step_interval_row: int = -1
    detail: str = ""

    @property
    def missing(self) -> int:
        """Rows without a command in the log (the logger did not get it)."""
        return self.rows - self.commands

    def to_dict(self) -> dict:
        return {
            "status": self.status,
            "rows": self.rows,
            "commands": self.commands,
            "missing": self.missing,
            "mismatched": self.mismatched,
            "max_power_diff_mw": float(self.max_power_diff_mw),
            "max_step_interval_ms": None if math.isnan(self.max_step_interval_ms) else self.max_step_interval_ms,
            "max_step_interval_row": self.max_step_interval_row,
            "detail": self.detail,
        }


@dataclass
class LoggedShot(ShotOutcome):
    """A shot result read from a log: a :class:`~retherm.transport.ShotOutcome`
    (what :class:`~retherm.transport.EngineClient` returns) plus where it came from."""

    log_path: str = ""
    logged_utime: int = 0  # when lcm-logger received the result, us since the Unix epoch
    source_id: int = 0  # the engine process whose AOM commands carried the shot (0: none in the log)
    aom: AomCheck | None = None  # the trace against the shot's AOM commands (None: not compared)
    # the longest time the probe's samples stopped during the shot (pulses never sent, or samples held while
    # the engine's commands kept coming: see _longest_gap_ms), from its first active command to its result on
    # the logger's clock, ms; NaN when the log has no OA samples (a recording of the engine's channels only)
    probe_max_gap_ms: float = math.nan


@dataclass
class LogDamage:
    """A stretch of a log file that is not a whole event."""

    path: str
    offset: int
    n_bytes: int
    what: str

    def __str__(self) -> str:
        return f"{self.path}: {self.what} ({self.n_bytes} bytes from byte {self.offset})"


@dataclass
class LogReadResult:
    """What :func:`read_logs` made of its logs.

    Attributes
    ----------
    datasets : list of Dataset
        One per finished shot, in log order, named ``<log>:shot<id>`` (the
        log's file name, or its path where two logs share a file name; a
        shot id seen again in the same log gets ``(2)``, ``(3)`` ...).
    skipped : Counter
        Shots not used, by reason: ``fault:<fault name>``, ``rejected``,
        ``aom_mismatch``, ``stalled``, ``bad_trace``, ``duplicate``.
    undecodable : Counter
        Events on the channels read here that did not decode, by channel.
    damage : list of LogDamage
        Stretches of the files that were not whole events (skipped).
    messages : list of str
        One line per skipped shot and per shot whose trace was not checked.
    errors : dict
        Data-set name -> message for the finished shots whose data are wrong
        (``aom_mismatch``, ``bad_trace``): failures, unlike faults and
        rejections (``read_errors`` of :func:`~retherm.sysid.identify_many`).
    logs : list of str
    shots : int
        Shot results read.
    """

    datasets: list[Dataset] = field(default_factory=list)
    skipped: Counter = field(default_factory=Counter)
    undecodable: Counter = field(default_factory=Counter)
    damage: list[LogDamage] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)
    logs: list[str] = field(default_factory=list)
    shots: int = 0

    @property
    def n_skipped(self) -> int:
        return sum(self.skipped.values())

    @property
    def n_undecodable(self) -> int:
        return sum(self.undecodable.values())

    def summary(self) -> str:
        """One line: shots, data sets, skipped by reason, undecodable events, damage."""
        why = ", ".join(f"{k} {v}" for k, v in sorted(self.skipped.items()))
        text = (
            f"{self.shots} shots in {len(self.logs)} log(s): {len(self.datasets)} became data sets,"
            f" {self.n_skipped} skipped" + (f" ({why})" if why else "")
        )
        text += f"; {self.n_undecodable} undecodable events"
        if self.undecodable:
            text += " (" + ", ".join(f"{k} {v}" for k, v in sorted(self.undecodable.items())) + ")"
        if self.damage:
            text += f"; {len(self.damage)} damaged stretch(es) of log skipped"
        return text

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "logs": list(self.logs),
            "shots": self.shots,
            "datasets": len(self.datasets),
            "skipped": dict(self.skipped),
            "undecodable": dict(self.undecodable),
            "damage": [str(d) for d in self.damage],
            "messages": list(self.messages),
            "errors": dict(self.errors),
        }


# --- reading a log ---------------------------------------------------------------------------------------------------


def _events(path: str, damage: list[LogDamage], progress=None) -> Iterator[lcm.Event]:
    """The events of one log; damaged stretches are skipped (to the next event
    the LCM reader can resynchronise on) and recorded in `damage`.
    `progress(n_bytes)` is told how far the reading has come."""
    try:
        log = lcm.EventLog(path, "r")
    except OSError as exc:
        raise DataFormatError(f"{path}: cannot open as an LCM log ({exc})") from exc
    try:
        size = log.size()
        end_ok = 0  # the end of the last whole event
        read_any = False
        count = 0
        while True:
            e = log.read_next_event()
            if e is None:
                if end_ok >= size:
                    break
                log.seek(end_ok + 1)  # the next event header after the damage
                e = log.read_next_event()
                if e is None:
                    if read_any:
                        damage.append(
                            LogDamage(
                                path, end_ok, size - end_ok, "ends in bytes that are not a whole event (truncated?)"
                            )
                        )
                    break
                # event header: sync word, event number, time stamp, channel and data lengths (28 bytes)
                start = log.tell() - (len(e.data) + len(e.channel.encode()) + 28)
                damage.append(LogDamage(path, end_ok, max(start - end_ok, 1), "bytes that are not an event"))
            read_any = True
            end_ok = log.tell()
            count += 1
            if progress is not None and count % 4096 == 0:
                progress(end_ok)
            yield e
        if not read_any and size > 0:
            raise DataFormatError(f"{path}: not an LCM log (no event could be read from its {size} bytes)")
        if progress is not None:
            progress(size)
    finally:
        log.close()


class _Segment(NamedTuple):
    """One engine's AOM commands of one run of a shot id, in sequence order."""

    source_id: int
    seq: np.ndarray
    state: np.ndarray
    power: np.ndarray
    utime: np.ndarray


class _AomIndex:
    """The AOM commands of a log that carry a shot id, by shot id and engine."""

    def __init__(self) -> None:
        # shot_id -> source_id -> [(seq, state, power_mw, utime)]
        self._by_shot: dict[int, dict[int, list[tuple[int, int, float, int]]]] = {}
        self._used: set[tuple[int, int, int]] = set()  # (shot_id, source_id, first seq) of matched segments

    def add(self, m: aom_command_t) -> None:
        if m.shot_id == 0:
            return
        rows = self._by_shot.setdefault(m.shot_id, {}).setdefault(m.source_id, [])
        # After its ending step an engine repeats DONE (or FAULT) with the
        # shot's id until the next shot or RESET; the first one is the trace's
        # last row, the rest are kept out (hours of an engine left in DONE).
        if m.state in _TERMINAL and rows and rows[-1][1] in _TERMINAL:
            return
        rows.append((m.seq, m.state, m.power_mw, m.utime))

    def segments(self, shot_id: int) -> list[_Segment]:
        """Every run of the shot id per engine, in sequence order: a run starts
        where an engine goes (back) to calibrating."""
        out = []
        for source, rows in self._by_shot.get(shot_id, {}).items():
            rows = sorted(rows)
            starts = [0] + [
                i for i in range(1, len(rows)) if rows[i][1] == _CALIBRATING and rows[i - 1][1] != _CALIBRATING
            ]
            for s, e in zip(starts, [*starts[1:], len(rows)]):
                seq, state, power, utime = zip(*rows[s:e])
                out.append(
                    _Segment(
                        source,
                        np.array(seq, dtype=np.int64),
                        np.array(state, dtype=int),
                        np.array(power, dtype=float),
                        np.array(utime, dtype=np.int64),
                    )
                )
        return out

    def match(self, m: shot_result_t) -> tuple[int, AomCheck]:
        """The engine and the check of a result's trace against its commands:
        the latest unused run of the shot id whose active commands end before
        the result."""
        n = int(m.n)
        best = None
        for seg in self.segments(m.shot_id):
            key = (m.shot_id, seg.source_id, int(seg.seq[0]))
            active = np.isin(seg.state, _ACTIVE)
            if key in self._used or not active.any():
                continue
            end = int(seg.utime[active].max())
            if end <= m.utime + _RESULT_SLACK_US and (best is None or end > best[0]):
                best = (end, seg, key)
        if best is None:
            return 0, AomCheck("unchecked", n, detail=f"no AOM command of shot {m.shot_id} before its result")
        _, seg, key = best
        self._used.add(key)
        return seg.source_id, _compare(m, seg)


def _compare(m: shot_result_t, seg: _Segment) -> AomCheck:
    """Align a shot's AOM commands with its trace by sequence number and
    compare power (as float32) and state row by row."""
    n = int(m.n)
    states = np.asarray(m.state, dtype=int)
    power = np.asarray(m.power_mw, dtype=np.float32)
    # Each state occupies one contiguous block of trace rows (calibrating,
    # controlling): a command in that state has its row inside the block,
    # which bounds the offset d = seq - row.
    lo, hi = -np.inf, np.inf
    for st in _ACTIVE:
        seqs = seg.seq[seg.state == st]
        if seqs.size == 0:
            continue
        rows = np.flatnonzero(states == st)
        if rows.size == 0 or rows[-1] - rows[0] + 1 != rows.size:
            return AomCheck(
                "disagree",
                n,
                detail=(
                    f"{seqs.size} AOM commands in state {STATE_NAMES.get(st, st)}, which the trace has"
                    f" {'in no row' if rows.size == 0 else 'in more than one block of rows'}"
                ),
            )
        lo = max(lo, int(seqs.max()) - int(rows[-1]))
        hi = min(hi, int(seqs.min()) - int(rows[0]))
    if lo > hi:
        return AomCheck(
            "disagree",
            n,
            detail=(
                f"the states of the shot's {seg.seq.size} AOM commands do not fit the trace's rows"
                f" (calibrating {int(np.sum(states == _CALIBRATING))},"
                f" controlling {int(np.sum(states == _CONTROLLING))})"
            ),
        )
    best = None
    # Several offsets fit only when commands at both ends of a block were lost:
    # the one under which the most commands agree is taken.
    for d in range(int(lo), int(min(hi, lo + _MAX_OFFSET_CANDIDATES - 1)) + 1):
        want = d + np.arange(n, dtype=np.int64)
        at = np.minimum(np.searchsorted(seg.seq, want), seg.seq.size - 1)
        rows = np.flatnonzero(seg.seq[at] == want)
        idx = at[rows]
        cmd_power = seg.power[idx].astype(np.float32)
        bad = (cmd_power != power[rows]) | (seg.state[idx] != states[rows])
        score = (int(bad.sum()), -rows.size)
        if best is None or score < best[0]:
            best = (score, rows, idx, cmd_power, bad)
    _, rows, idx, cmd_power, bad = best
    diff = np.abs(cmd_power.astype(float) - power[rows].astype(float))
    timing = {"max_power_diff_mw": float(diff.max()) if diff.size else 0.0}
    pairs = np.flatnonzero(np.diff(rows) == 1)  # consecutive rows that both have their command
    if pairs.size:
        step_us = seg.utime[idx[pairs + 1]] - seg.utime[idx[pairs]]
        j = int(np.argmax(step_us))
        timing.update(max_step_interval_ms=float(step_us[j]) * 1e-3, max_step_interval_row=int(rows[pairs[j]]))
    if not bad.any():
        return AomCheck("agree", n, commands=int(rows.size), **timing)
    i = int(np.flatnonzero(bad)[0])
    r, c = int(rows[i]), int(idx[i])
    detail = (
        f"{int(bad.sum())} of {rows.size} AOM commands disagree with the trace; first at"
        f" row {r} (t = {float(m.t_ms[r]):g} ms): trace {float(power[r]):.9g} mW"
        f" {STATE_NAMES.get(int(states[r]), states[r])}, AOM command {seg.power[c]:.9g} mW"
        f" {STATE_NAMES.get(int(seg.state[c]), int(seg.state[c]))} (seq {int(seg.seq[c])})"
    )
    return AomCheck("disagree", n, commands=int(rows.size), mismatched=int(bad.sum()), detail=detail, **timing)


def _read_one(path: str, undecodable: Counter, damage: list[LogDamage], progress=None) -> list[LoggedShot]:
    results: list[tuple[int, shot_result_t]] = []
    aom = _AomIndex()
    oa_rows: list[tuple[int, int, int]] = []  # every OA sample: (the logger's receive time, seq, its utime), us
    active_at: dict[tuple[int, int], list[int]] = {}  # (shot id, engine) -> logger times of its active commands
    for e in _events(path, damage, progress):
        if e.channel == OA_SAMPLE:
            o = decode_exactly(oa_sample_t, e.data)
            if o is None:
                undecodable[e.channel] += 1
            else:
                oa_rows.append((e.timestamp, o.seq, o.utime))
        elif e.channel == AOM_COMMAND:
            m = decode_exactly(aom_command_t, e.data)
            if m is None:
                undecodable[e.channel] += 1
            else:
                aom.add(m)
                if m.shot_id and m.state in _ACTIVE:
                    active_at.setdefault((m.shot_id, m.source_id), []).append(e.timestamp)
        elif e.channel == SHOT_RESULT:
            m = decode_exactly(shot_result_t, e.data)
            if m is None:
                undecodable[e.channel] += 1
            else:
                results.append((e.timestamp, m))
    oa = np.asarray(sorted(oa_rows), dtype=np.int64).reshape(-1, 3)
    previous: dict[tuple[int, int], int] = {}
    shots = []
    for logged_utime, m in results:
        out = LoggedShot.from_message(m)
        out.log_path = path
        out.logged_utime = int(logged_utime)
        if m.outcome != shot_result_t.OUTCOME_REJECTED:
            out.source_id, out.aom = aom.match(m)
            # the shot's span on the logger's clock: from its first active command after the previous result of
            # the same shot id and engine (else its rows at 1 ms before the result) to its result
            key = (int(m.shot_id), int(out.source_id))
            stamps = [t for t in active_at.get(key, ()) if previous.get(key, -1) < t <= logged_utime]
            t0 = min(stamps) if stamps else logged_utime - 1000 * int(m.n)
            previous[key] = logged_utime
            out.probe_max_gap_ms = probe_gap_ms(oa, t0, logged_utime, stamps)
        shots.append(out)
    return shots


def probe_gap_ms(oa: np.ndarray, t0_us: int, t1_us: int, aom_us: Sequence[int] = ()) -> float:
    """The longest time the probe's samples stopped during [t0, t1] (logger receive times), ms; the whole span
    when the log has samples but none there; NaN when it has none at all. `oa` rows: receive time, seq, utime,
    sorted by receive time; `aom_us`: the logger's receive times of the shot's AOM commands. Two ways a probe
    stops: pulses it never sent (a gap in the sequence numbers, at the probe's own period: the median of the
    samples' stamps per number), and samples that came late while the engine's commands kept arriving (a
    held probe or laser bridge, whose buffered pulses then come in a burst). The logger's own stalls do not
    count: it receives everything late at once, without a gap in the sequence and with no command between."""
    if oa.size == 0:
        return math.nan
    rows = oa[(oa[:, 0] >= t0_us) & (oa[:, 0] <= t1_us)]
    if rows.shape[0] < 2:
        return (t1_us - t0_us) * 1e-3
    order = np.argsort(rows[:, 1], kind="stable")
    dseq, dt = np.diff(rows[order, 1]), np.diff(rows[order, 2])
    one = dseq == 1
    period_us = float(np.median(dt[one])) if one.any() else 1e3 / 3.0
    gap_us = float(np.max(np.diff(np.unique(rows[:, 1])))) * period_us
    cmd = np.sort(np.asarray(aom_us, dtype=np.int64))
    if cmd.size:
        r = rows[:, 0]
        inside = np.searchsorted(cmd, r[1:], side="left") - np.searchsorted(cmd, r[:-1], side="right")
        waits = np.diff(r)[inside > 0]
        if waits.size:
            gap_us = max(gap_us, float(waits.max()))
    return gap_us * 1e-3


def _paths(paths: str | os.PathLike | Iterable[str | os.PathLike]) -> list[str]:
    if isinstance(paths, (str, os.PathLike)):
        return [os.fspath(paths)]
    return [os.fspath(p) for p in paths]


def _read_all(paths: Sequence[str], progress: bool) -> tuple[list[LoggedShot], Counter, list[LogDamage]]:
    undecodable: Counter = Counter()
    damage: list[LogDamage] = []
    for p in paths:
        if not Path(p).is_file():
            raise DataFormatError(f"{p}: no such log file")
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(os.path.getsize(p) for p in paths), unit="B", unit_scale=True, desc="read logs")
    shots: list[LoggedShot] = []
    done = 0
    try:
        for p in paths:
            tell = None
            if bar is not None:

                def tell(pos, base=done):
                    bar.n = base + pos
                    bar.refresh()

            shots.extend(_read_one(p, undecodable, damage, tell))
            done += os.path.getsize(p)
    finally:
        if bar is not None:
            bar.close()
    return shots, undecodable, damage


def read_shots(paths, progress: bool = False) -> list[LoggedShot]:
    """Every shot result of the logs, in log order, as :class:`LoggedShot`
    (a :class:`~retherm.transport.ShotOutcome`: a report can be built from a
    log as from the engine's answers), with its engine and AOM check.

    Raises
    ------
    DataFormatError
        A file that does not exist or is not an LCM log at all.
    """
    return _read_all(_paths(paths), progress)[0]


def stall(shot: LoggedShot, limit_ms: float = STALL_LIMIT_MS) -> str:
    """Why a shot's record is not a uniform 1 kHz record (a stall of the
    probe, the transport or the loop), or "" if it is: from the shot's own
    loop timing (the oldest OA sample a step ran on), from the OA samples in
    the log (the longest time they stopped while the loop ran: a held probe
    or laser bridge, during which the engine stepped on its clock without a
    sample and the laser applied its commands late) and from its AOM
    commands in the log (the longest time between two steps)."""
    age_ms = float(shot.timing.get("sample_age_max_us", 0.0)) * 1e-3
    if age_ms > limit_ms:
        return f"the loop ran on a {age_ms:.2f} ms old OA sample (limit {limit_ms:g} ms)"
    probe_limit_ms = limit_ms * PROBE_GAP_FRACTION
    if shot.probe_max_gap_ms > probe_limit_ms:
        return (
            f"the probe's samples stopped for {shot.probe_max_gap_ms:.2f} ms while the loop ran (limit"
            f" {probe_limit_ms:g} ms, two thirds of the loop's: the laser bridge is held with the probe)"
        )
    a = shot.aom
    if a is not None and a.max_step_interval_ms > limit_ms:
        r = a.max_step_interval_row
        return f"the steps of rows {r} and {r + 1} were {a.max_step_interval_ms:.2f} ms apart (limit {limit_ms:g} ms)"
    return ""


def _log_labels(paths: Sequence[str]) -> dict[str, str]:
    """How each log is named in data-set names: by its file name, or by its path where two logs share one."""
    names = Counter(Path(p).name for p in paths)
    return {p: Path(p).name if names[Path(p).name] == 1 else os.path.normpath(p) for p in paths}


def _skipped_unfinished(res: LogReadResult, s: LoggedShot, label: str) -> bool:
    """Count and report a rejected or faulted shot; whether `s` is one."""
    if s.outcome == "REJECTED":
        res.skipped["rejected"] += 1
        res.messages.append(f"{label}: skipped, rejected ({s.reason})")
        return True
    if s.outcome != "DONE":
        res.skipped[f"fault:{s.fault}"] += 1
        res.messages.append(f"{label}: skipped, {s.outcome} ({s.fault}: {s.reason})")
        return True
    return False


def _skipped_unusable(res: LogReadResult, s: LoggedShot, label: str, name: str, stall_limit_ms: float) -> bool:
    """Count and report a finished shot whose trace its AOM commands contradict, or that stalled; whether
    `s` is one (a contradicted trace is an error of data set `name`)."""
    if s.aom is not None and s.aom.status == "disagree":
        res.skipped["aom_mismatch"] += 1
        msg = f"{label}: skipped, its trace and its AOM commands disagree: {s.aom.detail}"
        res.messages.append(msg)
        res.errors[name] = msg
        return True
    why = stall(s, stall_limit_ms)
    if why:
        res.skipped["stalled"] += 1
        res.messages.append(f"{label}: skipped, stalled: {why}, not a uniform 1 kHz record of what the site received")
        return True
    return False


def _shot_metadata(s: LoggedShot) -> dict:
    """The data set's :attr:`~retherm.sysid.io.Dataset.metadata`: where in the logs the shot is and its check."""
    return {
        "log": s.log_path,
        "shot_id": int(s.shot_id),
        "aim_c": float(s.aim_c),
        "outcome": s.outcome,
        "controller_used": s.controller,
        "source_id": int(s.source_id),
        "utime": int(s.utime),
        "aom_check": s.aom.to_dict() if s.aom else None,
    }


def _take_shot(res: LogReadResult, s: LoggedShot, log: str, seen: Counter, unique: set, stall_limit_ms: float):
    """Add shot `s` of log `log` to `res`: as a data set, or as skipped with the reason."""
    label = f"{log}: shot {s.shot_id}"
    if _skipped_unfinished(res, s, label):
        return
    key = (s.log_path, s.shot_id, s.utime)
    if key in unique:  # the same result twice (heard twice by the logger)
        res.skipped["duplicate"] += 1
        res.messages.append(f"{label}: skipped, the same result again")
        return
    unique.add(key)
    seen[(log, s.shot_id)] += 1
    k = seen[(log, s.shot_id)]
    name = f"{log}:shot{s.shot_id}" + (f"({k})" if k > 1 else "")
    if _skipped_unusable(res, s, label, name, stall_limit_ms):
        return
    if s.aom is None or s.aom.status == "unchecked":
        res.messages.append(f"{label}: not cross-checked: {s.aom.detail if s.aom else 'no AOM commands'}")
    meta = _shot_metadata(s)
    try:
        res.datasets.append(dataset_from_trace(s.trace, name, s.log_path, meta))
    except DataFormatError as exc:
        res.skipped["bad_trace"] += 1
        res.messages.append(f"{label}: skipped, {exc}")
        res.errors[name] = str(exc)


def read_logs(paths, progress: bool = False, stall_limit_ms: float = STALL_LIMIT_MS) -> LogReadResult:
    """The data sets of every finished shot in the logs (see the module docstring).

    Parameters
    ----------
    paths : path or iterable of paths
        ``lcm-logger`` files.
    progress : bool
        A progress bar over the bytes of the files.
    stall_limit_ms : float
        A finished shot that stalled beyond this (:func:`stall`,
        :data:`STALL_LIMIT_MS`) is skipped as ``stalled``.

    Returns
    -------
    LogReadResult

    Raises
    ------
    DataFormatError
        A file that does not exist or is not an LCM log at all (damage inside
        a log is reported in the result, not raised).
    """
    paths = _paths(paths)
    shots, undecodable, damage = _read_all(paths, progress)
    res = LogReadResult(undecodable=undecodable, damage=damage, logs=paths, shots=len(shots))
    seen: Counter = Counter()
    unique: set[tuple[str, int, int]] = set()
    label_of = _log_labels(paths)
    for s in shots:
        _take_shot(res, s, label_of[s.log_path], seen, unique, stall_limit_ms)
    return res
