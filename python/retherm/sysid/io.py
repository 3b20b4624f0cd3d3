"""Reading input/output records: the CSV format and the traces of ``tools/shot.py``.

The data-set format is a CSV file per data set with a header row and the
columns ``t_ms,power_mw,delta_t_c`` (time in ms, laser power in mW,
temperature rise in degC), sampled uniformly (1 kHz for the retina data).
Lines starting with ``#`` are comments.  Other column names that mean the
same thing are accepted (see :data:`COLUMN_ALIASES`), so traces written by
``tools/shot.py`` or by lab software can be read as they are; an explicit
mapping can be passed as ``columns={"t": ..., "u": ..., "y": ...}``.

An *absolute* temperature column (``temperature_c``, ``temp_c``) is turned
into a rise over the mean of the leading samples at zero power (the OA
calibration phase); a trace without such samples is rejected. In the traces
of ``tools/shot.py`` the calibration rows have an empty temperature (the site
is at its known start temperature, to which the OA scale is calibrated): they
are dropped, and the first measured sample is taken as the start temperature
when the loop's first command is already non-zero.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import DataFormatError, IdentificationError

__all__ = ["Dataset", "COLUMN_ALIASES", "read_csv", "read_directory", "rise_over_start", "write_csv"]

#: accepted column names (lower case) and their scale to SI-ish units
COLUMN_ALIASES: dict[str, dict[str, float]] = {
    "t": {"t_ms": 1e-3, "time_ms": 1e-3, "t_s": 1.0, "time_s": 1.0, "t_us": 1e-6, "utime": 1e-6, "time_us": 1e-6},
    "u": {
        "power_mw": 1.0,
        "p_mw": 1.0,
        "laser_power_mw": 1.0,
        "power_cmd_mw": 1.0,
        "command_mw": 1.0,
        "u_mw": 1.0,
        "p_l_mw": 1.0,
        "applied_power_mw": 1.0,
    },
    "y": {
        "delta_t_c": 1.0,
        "dt_c": 1.0,
        "delta_t_meas_c": 1.0,
        "measured_delta_t_c": 1.0,
        "temperature_rise_c": 1.0,
        "rise_c": 1.0,
        "y_c": 1.0,
        "measured_dt_c": 1.0,
    },
    "y_abs": {"temperature_c": 1.0, "temp_c": 1.0, "t_abs_c": 1.0, "measured_temperature_c": 1.0},
}

#: files of a directory that are not data sets
IGNORED_FILES = ("truth.csv",)


@dataclass
class Dataset:
    """One input/output record.

    Attributes
    ----------
    name : str
        Data-set name (the file name without directory).
    power_mw : ndarray
        Input, laser power in mW.
    delta_t_c : ndarray
        Output, temperature rise in degC.
    ts_s : float
        Sample time in seconds.
    path : str
        Source file ('' when made in memory).
    t_s : ndarray
        Time of each sample in seconds (empty when made in memory).
    metadata : dict
        Where the record came from beyond its file, e.g. the shot of an
        engine log (:mod:`retherm.sysid.lcmlog`); JSON-ready values.
    """

    name: str
    power_mw: np.ndarray
    delta_t_c: np.ndarray
    ts_s: float = 1e-3
    path: str = ""
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    metadata: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.power_mw.size)


_TIME_SUFFIXES = (("_ms", 1e-3), ("_us", 1e-6), ("_s", 1.0))


def _time_scale(name: str, file: str) -> float:
    """Seconds per unit of a time column named by the user, from its suffix."""
    known = COLUMN_ALIASES["t"].get(name)
    if known is not None:
        return known
    for suffix, scale in _TIME_SUFFIXES:
        if name.endswith(suffix):
            return scale
    raise DataFormatError(f"{file}: time column '{name}' has no unit suffix (_ms, _s or _us): cannot tell its unit")


def _pick(header: list[str], role: str, columns: dict[str, str] | None, file: str = ""):
    low = [h.strip().lower() for h in header]
    if columns and role in columns:
        want = columns[role].strip().lower()
        if want not in low:
            raise DataFormatError(f"{file}: no column '{columns[role]}' (asked for as {role}=) in header {header}")
        scale = _time_scale(want, file) if role == "t" else 1.0
        return low.index(want), scale
    for alias, scale in COLUMN_ALIASES[role].items():
        if alias in low:
            return low.index(alias), scale
    return None, 1.0


def _float_or_nan(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")


def _read_rows(path: Path, name: str) -> list[list[str]]:
    """The file's rows without comments and blank lines (at least the header)."""
    try:
        with path.open(newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:  # csv.Error: e.g. a cell beyond the field limit
        raise DataFormatError(f"{name}: cannot read file ({exc})") from exc
    if not rows:
        raise DataFormatError(f"{name}: empty file, expected a header t_ms,power_mw,delta_t_c")
    return rows


def _header_columns(header: list[str], columns: dict[str, str] | None, name: str):
    """``(it, t_scale, iu, iy, absolute)``: the columns of time (or None), power and temperature, the time
    column's seconds per unit, and whether the temperature is absolute rather than a rise."""
    it, t_scale = _pick(header, "t", columns, name)
    iu, _ = _pick(header, "u", columns, name)
    iy, _ = _pick(header, "y", columns, name)
    absolute = False
    if columns and "y_abs" in columns:  # an absolute temperature named by the user
        iy, _ = _pick(header, "y_abs", columns, name)
        absolute = True
    elif iy is None and not (columns and "y" in columns):
        iy, _ = _pick(header, "y_abs", None, name)
        absolute = iy is not None
    missing = [r for r, i in (("power (power_mw)", iu), ("temperature rise (delta_t_c)", iy)) if i is None]
    if missing:
        raise DataFormatError(
            f"{name}: no {' and no '.join(missing)} column in header {header}; expected t_ms,power_mw,delta_t_c"
        )
    return it, t_scale, iu, iy, absolute


def _calibration_row_count(body: list[list[str]], iu: int, iy: int, name: str) -> int:
    """How many leading rows are OA calibration rows (empty temperature, laser off).

    Traces of tools/shot.py start with the OA calibration rows (laser off), whose temperature cell is
    empty: they are the known start temperature, not data.
    """
    calibration_rows = 0
    while (
        calibration_rows < len(body) and len(body[calibration_rows]) > iy and body[calibration_rows][iy].strip() == ""
    ):
        row = body[calibration_rows]
        if len(row) > iu and row[iu].strip() != "" and _float_or_nan(row[iu]) != 0.0:
            raise DataFormatError(
                f"{name}: row {calibration_rows + 2}: empty temperature while the laser is on ({row[iu]} mW)"
            )
        calibration_rows += 1
    return calibration_rows


def _numeric_rows(body, header, it, iu, iy, need, calibration_rows: int, name: str) -> np.ndarray:
    """The ``(t, u, y)`` values of the data rows (``nan`` time without a time column), rows named by their
    line in the file (the header is row 1)."""
    data = np.empty((len(body), 3))
    for k, row in enumerate(body, start=2 + calibration_rows):
        if len(row) <= max(need):
            raise DataFormatError(
                f"{name}: row {k} has {len(row)} values, expected {len(header)} (mismatched column lengths)"
            )
        try:
            vals = [float(row[i]) if i is not None else np.nan for i in (it, iu, iy)]
        except ValueError as exc:
            raise DataFormatError(f"{name}: row {k}: non-numeric value ({exc})") from exc
        data[k - 2 - calibration_rows] = vals
    if data.shape[0] < 2:
        raise DataFormatError(f"{name}: only {data.shape[0]} data row(s)")
    return data


def _sample_times(t_col, t_scale: float, n: int, ts_s: float | None, name: str):
    """``(t, ts)``: the time of each sample (s) and the sample time, from the time column (None: from
    `ts_s`); the sampling must be uniform and, when `ts_s` is given, at that rate."""
    if t_col is not None:
        t = t_col * t_scale
        if not np.all(np.isfinite(t)):
            raise DataFormatError(f"{name}: non-finite time stamps")
        dt = np.diff(t)
        ts = float(np.median(dt))
        if ts <= 0 or np.any(np.abs(dt - ts) > 0.01 * ts):
            bad = int(np.flatnonzero(np.abs(dt - ts) > 0.01 * ts)[0]) if ts > 0 else 0
            raise DataFormatError(
                f"{name}: non-uniform or non-increasing time stamps (step {ts:g} s expected, "
                f"row {bad + 3} differs); resample to a uniform rate first"
            )
    else:
        if ts_s is None:
            raise DataFormatError(f"{name}: no time column (t_ms) and no sample time given")
        ts = float(ts_s)
        t = np.arange(n) * ts
    if ts_s is not None and abs(ts - ts_s) > 0.01 * ts_s:
        raise DataFormatError(f"{name}: sample time {ts:g} s differs from the expected {ts_s:g} s")
    return t, ts


def read_csv(path: str | Path, columns: dict[str, str] | None = None, ts_s: float | None = None) -> Dataset:
    """Read one data set from a CSV file.

    Parameters
    ----------
    path : str or Path
    columns : dict, optional
        Explicit column names for roles ``"t"`` (time), ``"u"`` (power, mW)
        and ``"y"`` (temperature rise, degC) or ``"y_abs"`` (absolute
        temperature, degC, turned into the rise over the leading zero-power
        samples).  The unit of a time column comes from its name's suffix
        (``_ms``, ``_s``, ``_us``); a name without one is an error, and so is a
        named column that the file does not have.
    ts_s : float, optional
        Sample time, needed only when the file has no time column.

    Returns
    -------
    Dataset

    Raises
    ------
    DataFormatError
        Unreadable file, missing columns, a short row or a non-numeric cell
        (the message names the file and the row), non-uniform sampling.
    """
    path = Path(path)
    name = path.name
    rows = _read_rows(path, name)
    header, body = rows[0], rows[1:]
    it, t_scale, iu, iy, absolute = _header_columns(header, columns, name)
    need = [i for i in (it, iu, iy) if i is not None]
    calibration_rows = 0
    if absolute:  # drop the leading calibration rows of a shot trace (their power must be zero)
        calibration_rows = _calibration_row_count(body, iu, iy, name)
        body = body[calibration_rows:]
    data = _numeric_rows(body, header, it, iu, iy, need, calibration_rows, name)
    u, y = data[:, 1], data[:, 2]
    t, ts = _sample_times(data[:, 0] if it is not None else None, t_scale, u.size, ts_s, name)
    if absolute:
        y = rise_over_start(name, u, y, calibrated=calibration_rows > 0)
    return Dataset(name=name, power_mw=u, delta_t_c=y, ts_s=ts, path=str(path), t_s=t)


def rise_over_start(name: str, power_mw: np.ndarray, temperature_c: np.ndarray, calibrated: bool) -> np.ndarray:
    """The temperature rise over the start temperature of a record.

    The start temperature is the mean of the leading zero-power samples. In a
    calibrated shot trace (the engine's, from loop start on; `calibrated`) the
    laser may already be on at the first sample, which then reads the start
    temperature: the site is still at the known temperature to which the OA
    scale was calibrated. One rule for the CSV traces of ``tools/shot.py`` and
    the engine's own logs (:mod:`retherm.sysid.lcmlog`).

    Raises
    ------
    DataFormatError
        No leading zero-power sample and not `calibrated`.
    """
    u = np.asarray(power_mw, dtype=float)
    y = np.asarray(temperature_c, dtype=float)
    lead = 0
    while lead < u.size and u[lead] == 0:
        lead += 1
    if lead == 0 and calibrated:
        lead = 1
    if lead == 0:
        raise DataFormatError(
            f"{name}: absolute temperature without leading zero-power samples, cannot compute the rise"
        )
    return y - np.mean(y[:lead])


def read_directory(directory: str | Path, pattern: str = "*.csv", columns: dict[str, str] | None = None):
    """Read every data set of a directory, collecting errors instead of stopping.

    Parameters
    ----------
    directory : str or Path
    pattern : str, default "*.csv"
        Glob pattern; ``truth.csv`` (written by ``tools/gen_data.py``) is skipped.
    columns : dict, optional
        See :func:`read_csv`.

    Returns
    -------
    datasets : list of Dataset
        In file-name order.
    errors : dict
        File name -> error message for files that could not be read.

    Raises
    ------
    IdentificationError
        The directory does not exist.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise IdentificationError(f"{directory}: not a directory")
    datasets, errors = [], {}
    for p in sorted(directory.glob(pattern)):
        if p.name in IGNORED_FILES or not p.is_file():
            continue
        try:
            datasets.append(read_csv(p, columns))
        except IdentificationError as exc:
            errors[p.name] = str(exc)
    return datasets, errors


def write_csv(path: str | Path, t_ms, power_mw, delta_t_c, comment: str | None = None) -> None:
    """Write one data set in the ``t_ms,power_mw,delta_t_c`` format."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        fh.write("t_ms,power_mw,delta_t_c\n")
        for t, u, y in zip(t_ms, power_mw, delta_t_c):
            fh.write(f"{t:.6g},{u:.6g},{y:.9g}\n")
