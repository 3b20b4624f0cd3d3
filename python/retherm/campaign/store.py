"""A campaign on disk: ``campaign.json`` (how it was run), ``shots.csv`` (one
row per shot, named columns) and ``traces/<config>.npz`` (the 1 kHz traces).

The CSV is what a spreadsheet or pandas reads; the traces are float32 as the
engine publishes them, padded with NaN (state -1) to the longest shot.
"""

from __future__ import annotations

import csv
import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retherm.campaign.figures import FIGURE_COLUMNS, ShotFigures
from retherm.campaign.shot import TRACE_KEYS, CampaignShot
from retherm.campaign.sites import Site

SHOT_COLUMNS = (
    "config",
    "site_index",
    "site",
    "tau_ms",
    "kappa_c_per_mw",
    "aim_c",
    "start_c",
    "seed",
    "attempts",
    "outcome",
    "fault",
    "reason",
    "controller",
    "stall_reasons",
    "shot_id",
    "dose",
    "true_dose",
    "dose_target",
    "dose_reached",
    "t_dose_ms",
    *FIGURE_COLUMNS,
    *(f"true_{c}" for c in FIGURE_COLUMNS),
)


#: columns a campaign written before they existed may lack (read as empty)
OPTIONAL_COLUMNS = ("stall_reasons", "shot_id", "dose", "true_dose", "dose_target", "dose_reached", "t_dose_ms")


class CampaignFormatError(ValueError):
    """A campaign directory that cannot be read; the message names the file and what is wrong."""


@dataclass
class Campaign:
    meta: dict  # campaign.json
    shots: list[CampaignShot] = field(default_factory=list)

    def configs(self) -> list[str]:
        return [c["label"] for c in self.meta["configs"]]

    def of(self, label: str) -> list[CampaignShot]:
        return [s for s in self.shots if s.config == label]


def _num(v: float) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.9g}"


def write_campaign(out: Path, campaign: Campaign) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "campaign.json").write_text(json.dumps(campaign.meta, indent=1, default=_jsonable))
    with open(out / "shots.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(SHOT_COLUMNS)
        for s in campaign.shots:
            tf = s.true_figures.as_dict() if s.true_figures is not None else {}
            w.writerow(
                [
                    s.config,
                    s.site_index,
                    s.site.name,
                    _num(s.site.tau_ms),
                    _num(s.site.kappa_c_per_mw),
                    _num(s.aim_c),
                    _num(s.start_c),
                    s.seed,
                    s.attempts,
                    s.outcome,
                    s.fault,
                    s.reason,
                    s.controller,
                    " | ".join(s.stall_faults),
                    s.shot_id,
                    _num(s.dose),
                    _num(s.true_dose),
                    _num(s.dose_target),
                    int(s.dose_reached),
                    _num(s.t_dose_ms),
                    *(_num(v) for v in s.figures.as_dict().values()),
                    *(_num(tf.get(c, math.nan)) for c in FIGURE_COLUMNS),
                ]
            )
    (out / "traces").mkdir(exist_ok=True)
    for label in campaign.configs():
        shots = campaign.of(label)
        if not shots:
            continue
        n = max(len(s.trace.get("t_ms", ())) for s in shots)
        arrays = {k: np.full((len(shots), n), np.nan, dtype=np.float32) for k in TRACE_KEYS if k != "state"}
        arrays["state"] = np.full((len(shots), n), -1, dtype=np.int8)
        truth = any(s.true_temperature_c is not None for s in shots)
        if truth:
            arrays["true_temperature_c"] = np.full((len(shots), n), np.nan, dtype=np.float32)
        for i, s in enumerate(shots):
            for k in TRACE_KEYS:
                v = s.trace.get(k)
                if v is not None:
                    arrays[k][i, : len(v)] = v
            if truth and s.true_temperature_c is not None:
                arrays["true_temperature_c"][i, : len(s.true_temperature_c)] = s.true_temperature_c
        np.savez_compressed(out / "traces" / f"{label}.npz", **arrays)


def _f(row: dict, key: str) -> float:
    v = row[key]
    return float(v) if v != "" else math.nan


#: the types of campaign.json's keys that readers use (a key may be absent or null: older campaigns)
META_TYPES = {
    "command": str,
    "date": str,
    "mode": str,
    "lcm_url": str,
    "seed": int,
    "aims_c": list,
    "noise_c": (int, float),
    "duration_ms": (int, float),
    "start_c": (int, float),
    "site_source": str,
    "models": str,
    "models_sha256": str,
    "sites": list,
    "versions": dict,
    "git": str,
    "machine": dict,
    "engine": dict,
    "status": str,
    "error": str,
    "shots_planned": int,
    "wall_s": (int, float),
    "shots": int,
    "stats": list,
}
#: the types of the keys of each configs[] entry
CONFIG_ENTRY_TYPES = {
    "label": str,
    "path": str,
    "copy": str,
    "sha256": str,
    "controller": str,
    "power_max_mw": (int, float),
}


def _check_meta_types(meta: dict, where: Path) -> None:
    """Every key a reader uses has its type (bool is not a number), else a CampaignFormatError naming it."""

    def check(key: str, value, want, name: str) -> None:
        if value is None:
            return
        numeric = want in ((int, float), int)
        if not isinstance(value, want) or (numeric and isinstance(value, bool)):
            names = "a number" if numeric else f"a JSON {want.__name__}"
            raise CampaignFormatError(f"{where}: {name} = {value!r} must be {names}")

    for key, want in META_TYPES.items():
        check(key, meta.get(key), want, key)
    for i, entry in enumerate(meta["configs"]):
        for key, want in CONFIG_ENTRY_TYPES.items():
            check(key, entry.get(key), want, f"configs[{i}].{key}")


def load_campaign(path: Path | str, traces: bool = True) -> Campaign:
    """Read a campaign directory written by :func:`write_campaign`."""
    path = Path(path)
    try:
        meta = json.loads((path / "campaign.json").read_text())
        with open(path / "shots.csv", newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            missing = [c for c in SHOT_COLUMNS if c not in (reader.fieldnames or []) and c not in OPTIONAL_COLUMNS]
    except (OSError, ValueError) as exc:
        raise CampaignFormatError(f"{path}: not a campaign directory ({exc})") from exc
    if (
        not isinstance(meta, dict)
        or not isinstance(meta.get("configs"), list)
        or not all(isinstance(c, dict) and "label" in c for c in meta["configs"])
    ):
        raise CampaignFormatError(f"{path / 'campaign.json'}: needs a list 'configs' of entries with a 'label'")
    if missing:
        raise CampaignFormatError(f"{path / 'shots.csv'}: missing columns {missing}")
    _check_meta_types(meta, path / "campaign.json")
    camp = Campaign(meta)
    for line, r in enumerate(rows, start=2):
        try:
            fig = ShotFigures(*(_f(r, c) for c in FIGURE_COLUMNS))
            tvals = [_f(r, f"true_{c}") for c in FIGURE_COLUMNS]
            camp.shots.append(
                CampaignShot(
                    config=r["config"],
                    site_index=int(r["site_index"]),
                    site=Site(r["site"], float(r["tau_ms"]), float(r["kappa_c_per_mw"])),
                    aim_c=float(r["aim_c"]),
                    start_c=float(r["start_c"]),
                    seed=int(r["seed"]),
                    outcome=r["outcome"],
                    fault=r["fault"],
                    reason=r["reason"],
                    controller=r["controller"],
                    figures=fig,
                    true_figures=None if all(math.isnan(v) for v in tvals) else ShotFigures(*tvals),
                    attempts=int(r["attempts"]),
                    shot_id=int(r.get("shot_id") or 0),
                    stall_faults=[x for x in (r.get("stall_reasons") or "").split(" | ") if x],
                    dose=_f(r, "dose") if r.get("dose") is not None else math.nan,
                    true_dose=_f(r, "true_dose") if r.get("true_dose") is not None else math.nan,
                    dose_target=float(r.get("dose_target") or 0.0),
                    dose_reached=(r.get("dose_reached") or "0") == "1",
                    t_dose_ms=_f(r, "t_dose_ms") if r.get("t_dose_ms") is not None else math.nan,
                )
            )
        except (ValueError, TypeError) as exc:
            raise CampaignFormatError(f"{path / 'shots.csv'}, line {line}: {exc}") from exc
    if traces:
        for label in camp.configs():
            shots = camp.of(label)
            f = path / "traces" / f"{label}.npz"
            if not shots or not f.exists():
                continue
            try:
                with np.load(f) as npz:
                    z = {k: npz[k] for k in npz.files}  # once: each NpzFile access decompresses the array again
            except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
                raise CampaignFormatError(f"{f}: cannot read the traces ({type(exc).__name__}: {exc})") from exc
            missing = [k for k in TRACE_KEYS if k not in z]
            if missing:
                raise CampaignFormatError(f"{f}: missing trace arrays {missing}")
            if z["t_ms"].shape[0] != len(shots):
                raise CampaignFormatError(f"{f}: {z['t_ms'].shape[0]} traces for {len(shots)} shots of {label}")
            arrays = [k for k in (*TRACE_KEYS, "true_temperature_c") if k in z]
            odd = [k for k in arrays if z[k].ndim != 2 or z[k].shape != z["t_ms"].shape]
            if odd:
                raise CampaignFormatError(f"{f}: trace arrays {odd} are not shaped as t_ms {z['t_ms'].shape}")
            for i, s in enumerate(shots):
                keep = z["state"][i] >= 0
                s.trace = {k: z[k][i][keep] for k in TRACE_KEYS}
                if "true_temperature_c" in z:
                    s.true_temperature_c = z["true_temperature_c"][i][keep]
    return camp


def _jsonable(x):
    if isinstance(x, Path):
        return str(x)
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)
