"""The console's table of shots: one row per shot result heard since it started.

A row holds the paper's figures as the engine computed them (t_rise, M,
T_ratio, peak power, energy), M_fit from the trace (:func:`retherm.metrics.fit_overshoot_pct`),
the outcome and its reason, and the 1 kHz trace, downloadable as the CSV of
:mod:`retherm.trace_io` (the format ``tools/identify.py`` reads).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from retherm.metrics import fit_overshoot_pct
from retherm.trace_io import trace_csv_text
from retherm.transport import ShotOutcome


def finite_or_none(x: float) -> float | None:
    """JSON has no NaN: an undefined figure is null."""
    return float(x) if math.isfinite(x) else None


def peak_time_ms(t_ms, temperature_c) -> float:
    """When a trace's highest temperature from loop start on was measured, ms; NaN if never."""
    t = np.asarray(t_ms, dtype=float)
    y = np.asarray(temperature_c, dtype=float)
    keep = (t >= 0) & np.isfinite(y)
    return float(t[keep][np.argmax(y[keep])]) if keep.any() else math.nan


#: the result's own fields that a row shows (retherm.transport.ShotOutcome)
RESULT_FIELDS = (
    "shot_id",
    "outcome",
    "fault",
    "reason",
    "aim_c",
    "t_rise_ms",
    "overshoot_pct",
    "t_ratio_pct",
    "peak_temperature_c",
    "peak_power_mw",
    "energy_mj",
    "controller",
    "dose",
    "dose_target",
    "dose_reached",
    "t_dose_ms",
    "dose_rel_sd",
)


@dataclass
class ShotRow:
    """One shot as the console shows it: the engine's result, M_fit and the
    time of the peak from its trace (NaN where undefined), when it arrived."""

    result: ShotOutcome
    m_fit_pct: float
    peak_t_ms: float  # when the peak temperature was measured, ms from loop start
    received_unix_s: float

    @classmethod
    def from_outcome(cls, out: ShotOutcome, received_unix_s: float | None = None) -> ShotRow:
        tr = out.trace
        return cls(
            out,
            fit_overshoot_pct(tr["t_ms"], tr["temperature_c"], out.aim_c),
            peak_time_ms(tr["t_ms"], tr["temperature_c"]),
            time.time() if received_unix_s is None else received_unix_s,
        )

    @property
    def shot_id(self) -> int:
        return self.result.shot_id

    @property
    def trace(self) -> dict:
        return self.result.trace

    @property
    def rows(self) -> int:
        return len(self.result.trace["t_ms"])

    def csv_text(self) -> str:
        """The trace as ``tools/shot.py --out`` writes it."""
        return trace_csv_text(self.trace)

    def as_json(self) -> dict:
        """The row for the page (no trace; figures null where undefined)."""
        out = {}
        for k in RESULT_FIELDS:
            v = getattr(self.result, k)
            out[k] = finite_or_none(v) if isinstance(v, float) else v
        out["m_fit_pct"] = finite_or_none(self.m_fit_pct)
        out["peak_t_ms"] = finite_or_none(self.peak_t_ms)
        out["rows"] = self.rows
        out["received_unix_s"] = self.received_unix_s
        out["csv"] = f"/api/shots/{self.shot_id}.csv" if self.rows else None
        return out


class ShotTable:
    """The shots since the console started, newest last; at most `capacity`
    (the oldest are forgotten). A shot id heard again replaces its row."""

    def __init__(self, capacity: int = 1000):
        self.capacity = capacity
        self._rows: OrderedDict[int, ShotRow] = OrderedDict()

    def add(self, row: ShotRow) -> None:
        self._rows.pop(row.shot_id, None)
        self._rows[row.shot_id] = row
        while len(self._rows) > self.capacity:
            self._rows.popitem(last=False)

    def get(self, shot_id: int) -> ShotRow | None:
        return self._rows.get(shot_id)

    def rows(self) -> list[ShotRow]:
        return list(self._rows.values())

    def __len__(self) -> int:
        return len(self._rows)
