"""What the report reads: the campaign directory, its config files (found by their sha256) and the models file."""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from retherm import configs
from retherm.campaign.provenance import sha256_file
from retherm.campaign.store import Campaign, CampaignFormatError, load_campaign
from retherm.locations import checkout

from .fmt import rel_repo

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib


class ReportInputError(ValueError):
    """A models file or campaign directory the report cannot use; the message names the file."""


def load_campaign_dir(campaign_dir: Path) -> Campaign:
    if not campaign_dir.is_dir():
        raise CampaignFormatError(f"{campaign_dir}: no such campaign directory")
    try:
        camp = load_campaign(campaign_dir)
    except CampaignFormatError:
        raise
    except KeyError as exc:  # campaign.json without configs or labels, a traces file without an array
        raise CampaignFormatError(f"{campaign_dir}: campaign.json or a file in traces/ lacks {exc}") from exc
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise CampaignFormatError(f"{campaign_dir}: cannot read a file in traces/ ({exc})") from exc
    meta = camp.meta
    if not isinstance(meta.get("configs"), list) or not all("label" in c for c in meta["configs"]):
        raise CampaignFormatError(f"{campaign_dir / 'campaign.json'}: 'configs' must be a list of configs with labels")
    labels = set(camp.configs())
    strange = sorted({s.config for s in camp.shots} - labels)
    if strange:
        raise CampaignFormatError(
            f"{campaign_dir / 'shots.csv'}: shots of configs {strange} that campaign.json"
            f" does not list ({sorted(labels)})"
        )
    return camp


def candidates(path_text: str, campaign_dir: Path) -> list[Path]:
    p = Path(path_text)
    if p.is_absolute():
        return [p]
    root = checkout()
    return [Path.cwd() / p, *([root / p] if root is not None else []), campaign_dir / p]


def _shipped_config(name: str) -> list[Path]:
    """The shipped config of that file name, if retherm has one (retherm.configs)."""
    try:
        return [configs.config_dir() / name]
    except FileNotFoundError:
        return []


@dataclass
class ConfigFile:
    entry: dict  # campaign.json's config entry
    path: Path | None  # a file with the recorded sha256, None if none found
    status: str  # what the report says about the file
    cfg: object = None  # retherm._core.EngineConfig
    toml: dict = field(default_factory=dict)


def find_config(entry: dict, campaign_dir: Path) -> ConfigFile:
    want = entry.get("sha256", "")
    recorded = entry.get("path", "")
    cands = candidates(recorded, campaign_dir) if recorded else []
    first = next((c for c in cands if c.is_file()), None)
    extra = [campaign_dir / "configs" / f"{entry['label']}.toml"]
    if recorded:
        extra += _shipped_config(Path(recorded).name)
    for c in [*cands, *extra]:
        try:
            if c.is_file() and sha256_file(c) == want:
                status = "unchanged" if c in cands else f"moved: the same file is {rel_repo(c)}"
                return ConfigFile(entry, c, status)
        except OSError:
            continue
    if first is not None:
        return ConfigFile(entry, None, "**changed since the campaign** (its sha256 differs): settings not shown")
    return ConfigFile(entry, None, "**missing**: settings not shown")


def read_config(cf: ConfigFile) -> None:
    if cf.path is None:
        return
    from retherm import _core

    text = cf.path.read_text()
    try:
        cf.cfg = _core.ParseEngineConfig(text, str(cf.path))
        cf.toml = tomllib.loads(text)
    except (ValueError, RuntimeError, tomllib.TOMLDecodeError) as exc:
        cf.status = f"**not readable now** ({exc})"
        cf.cfg, cf.path = None, None


@dataclass
class Identification:
    path: Path
    sha256: str
    structure: str
    summary: dict
    correlation: dict
    models: list  # SimpleNamespace(tau_ms, kappa, bfr, flags) of the chosen model of each data set
    failed: int

    def unflagged(self) -> list:
        """The models with no flag and a finite tau and kappa."""
        return [m for m in self.models if not m.flags and math.isfinite(m.tau_ms) and math.isfinite(m.kappa)]


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _chosen_model(m) -> SimpleNamespace:
    """A data set's chosen model (a models_file.DatasetModel) as the report uses it."""
    return SimpleNamespace(
        name=m.name,
        structure=m.structure,
        tau_ms=m.number("tau_ms"),
        kappa=m.number("kappa"),
        bfr=m.number("bfr", math.nan),
        flags=m.flags,
    )


def load_identification(path: Path | str) -> Identification:
    """The chosen models, Table 1 summary and correlation of a ``tools/identify.py`` models file
    (read by :mod:`retherm.sysid.models_file`, the one reader)."""
    from retherm.sysid import models_file
    from retherm.sysid.population import PAPER_CORRELATION, table1

    path = Path(path)
    try:
        mf = models_file.read(path)
        models = [_chosen_model(m) for m in mf.chosen_models()]
        failed = len(mf.failed())
    except models_file.ModelsFileError as exc:
        what = "not a models file of tools/identify.py"
        why = exc.problem if exc.problem.startswith(what) else f"{what} ({exc.problem})"
        raise ReportInputError(f"{path}: {why}") from exc
    try:
        summary = mf.summary()
    except models_file.ModelsFileError:  # the file's own summary is missing or malformed: the same from its models
        summary = table1(models)
    try:
        corr = mf.correlation()
        if corr.get("slope_per_s") is None:
            corr = {"slope_per_s": None, "note": "none in the file"}
    except models_file.ModelsFileError:
        corr = {"slope_per_s": None, "note": "none in the file"}
    corr = {"method": "?", **corr, "paper": PAPER_CORRELATION}
    structures = sorted({m.structure for m in models})
    return Identification(path, mf.sha256, "/".join(structures) or "?", summary, corr, models, failed)


def models_path(meta: dict, models: Path | None, campaign_dir: Path, notes: list[str]) -> Path | None:
    if models is not None:
        if not Path(models).is_file():
            raise ReportInputError(f"{models}: no such models file")
        if meta.get("models") and Path(meta["models"]).name != Path(models).name:
            notes.append(
                f"Table 1 is of `{models}` (given to the report), not of `{meta['models']}` that the"
                " campaign drew its sites from."
            )
        return Path(models)
    if not meta.get("models"):
        return None
    for c in candidates(meta["models"], campaign_dir):
        if c.is_file():
            return c
    notes.append(
        f"The models file `{meta['models']}` the campaign drew its sites from is not found now: Table 1 is"
        " of the treated sites; pass `--models FILE` to the report to show the identification."
    )
    return None


def power_limits(files: list[ConfigFile]) -> dict[str, float]:
    """P_lim of each config, mW: campaign.json's, else the file's; inf if neither says."""
    limits = {}
    for cf in files:
        lim = cf.entry.get("power_max_mw")
        if lim is None and cf.cfg is not None:
            lim = cf.cfg.limits.power_max_mw
        limits[cf.entry["label"]] = float(lim) if lim is not None else math.inf
    return limits
