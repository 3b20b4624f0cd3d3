"""Reading and writing the 1 kHz shot traces as CSV.

Columns: ``t_ms,temperature_c,power_mw,state,reference_c,dose`` - ms from loop
start (negative during calibration), measured temperature in degC, the
commanded power in mW, the engine state name, the prefiltered reference
in degC (empty while calibrating) and the thermal dose Omega so far (the
engine's [dose] integral; 0 while calibrating). A trace without a dose (a
file written before the engine traced it, or a dict without one) has no
``dose`` column; the reader takes files with or without it.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from retherm.transport import STATE_NAMES

TRACE_COLUMNS = ("t_ms", "temperature_c", "power_mw", "state", "reference_c")
#: columns written when the trace has them, and read when the file has them
OPTIONAL_COLUMNS = ("dose",)


def _fmt(v: float) -> str:
    """9 significant digits: every float32 of the engine's trace round-trips."""
    if math.isnan(v):
        return ""
    return f"{v:.9g}"  # inf is written as inf


def _write_rows(f, trace: dict) -> None:
    w = csv.writer(f)
    extra = [c for c in OPTIONAL_COLUMNS if c in trace]
    w.writerow(TRACE_COLUMNS + tuple(extra))
    for i in range(len(trace["t_ms"])):
        w.writerow(
            [
                _fmt(float(trace["t_ms"][i])),
                _fmt(float(trace["temperature_c"][i])),
                _fmt(float(trace["power_mw"][i])),
                STATE_NAMES.get(int(trace["state"][i]), str(int(trace["state"][i]))),
                _fmt(float(trace["reference_c"][i])),
            ]
            + [_fmt(float(trace[c][i])) for c in extra]
        )


def write_trace_csv(path: Path | str, trace: dict) -> Path:
    """Write a trace dict (arrays t_ms, temperature_c, power_mw, state, reference_c; dose if it has one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        _write_rows(f, trace)
    return path


def trace_csv_text(trace: dict) -> str:
    """The CSV that :func:`write_trace_csv` writes, as text (e.g. for a download)."""
    f = io.StringIO(newline="")
    _write_rows(f, trace)
    return f.getvalue()


def read_trace_csv(path: Path | str) -> dict:
    """Read a trace written by :func:`write_trace_csv` (state kept as names; ``dose`` only if the file has it)."""
    path = Path(path)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        fields = reader.fieldnames or []
    missing = [c for c in TRACE_COLUMNS if c not in fields]
    if missing:
        raise ValueError(f"{path}: missing columns {missing} (expected {','.join(TRACE_COLUMNS)})")

    def col(name):
        return np.array([float(r[name]) if r[name] != "" else np.nan for r in rows])

    out = {
        "t_ms": col("t_ms"),
        "temperature_c": col("temperature_c"),
        "power_mw": col("power_mw"),
        "reference_c": col("reference_c"),
        "state": np.array([r["state"] for r in rows]),
    }
    for c in OPTIONAL_COLUMNS:
        if c in fields:
            out[c] = col(c)
    return out
