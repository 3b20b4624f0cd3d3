"""The sites a campaign treats: from the paper's band, a truth file or identified models.

A site is a first-order thermal response (tau_ms, kappa_c_per_mw) with a name
that says where it came from. Every source is drawn reproducibly from a seed.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retherm import _core
from retherm.band import UncertaintySet


class SiteSourceError(ValueError):
    """A truth or models file that cannot give sites; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Site:
    name: str
    tau_ms: float
    kappa_c_per_mw: float


#: the fields of a site in the plant's validation (retherm._core.ThermalSiteParams) and in a truth or models file
_FIELDS = {"site.tau_ms": "tau_ms", "site.kappa_c_per_mw": "kappa"}


def _number(value, field: str, where: str) -> float:
    """`value` of `field` as a float: a number, or the text of one; else a SiteSourceError naming where."""
    if isinstance(value, (str, int, float)) and not isinstance(value, bool):
        try:
            return float(value)
        except (ValueError, OverflowError):
            pass
    raise SiteSourceError(
        f"{where}: {field} " + ("has no value" if value is None else f"{value!r:.40} is not a number")
    )


def _check(name: str, tau_ms, kappa, where: str) -> Site:
    """The site, checked against the plant's own ranges (ThermalSiteParams::Validate, the C++ the plant runs)."""
    where = f"{where} (site {name!r})"
    site = Site(name, _number(tau_ms, "tau_ms", where), _number(kappa, "kappa", where))
    try:
        _core.ThermalSiteParams(site.tau_ms, site.kappa_c_per_mw).Validate()
    except ValueError as exc:
        msg = str(exc)
        field = next((f for key, f in _FIELDS.items() if msg.startswith(key + " ")), "site")
        raise SiteSourceError(f"{where}: {field} out of the plant's range ({msg})") from None
    return site


def paper_band_sites(n: int, seed: int) -> list[Site]:
    """n sites drawn over the paper's band: tau uniform over Table 1's range,
    kappa from Eq. 4 (kappa = 17.33 tau + 0.36) plus a uniform offset within
    its +-0.2 band, clipped to Table 1's kappa range."""
    if n < 1:
        raise ValueError(f"the number of sites must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    band = UncertaintySet.paper()
    tau = rng.uniform(band.tau_min_ms, band.tau_max_ms, n)
    kappa = np.clip(
        band.centre_kappa(tau) + rng.uniform(-band.band, band.band, n),
        band.kappa_min,
        band.kappa_max,
    )
    return [Site(f"band{i + 1:03d}", float(t), float(k)) for i, (t, k) in enumerate(zip(tau, kappa))]


def _pick(sites: list[Site], n: int | None, seed: int) -> list[Site]:
    if n is None or n >= len(sites):
        return sites
    if n < 1:
        raise ValueError(f"the number of sites must be >= 1, got {n}")
    idx = np.sort(np.random.default_rng(seed).choice(len(sites), n, replace=False))
    return [sites[i] for i in idx]


def truth_sites(path: Path | str, n: int | None = None, seed: int = 0) -> list[Site]:
    """Sites of a truth file (``tools/gen_data.py``'s truth.csv: name,tau_ms,kappa,...); n of them at random."""
    path = Path(path)
    sites = []
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            if not {"tau_ms", "kappa"} <= set(reader.fieldnames or ()):
                raise SiteSourceError(f"{path}: a truth file needs the columns tau_ms and kappa (and optionally name)")
            for r in reader:
                where = f"{path}, line {reader.line_num}"
                if None in r:
                    raise SiteSourceError(f"{where}: more fields than the header's {len(reader.fieldnames)}")
                name = (r.get("name") or f"row{len(sites) + 1}").removesuffix(".csv")
                sites.append(_check(name, r["tau_ms"], r["kappa"], where))
    except OSError as exc:
        raise SiteSourceError(f"{path}: cannot read truth file: {exc}") from None
    except UnicodeDecodeError as exc:
        raise SiteSourceError(f"{path}: not UTF-8 text ({exc})") from None
    except csv.Error as exc:
        raise SiteSourceError(f"{path}, line {reader.line_num + 1}: not CSV ({exc})") from None
    if not sites:
        raise SiteSourceError(f"{path}: a truth file with no rows of sites")
    return _pick(sites, n, seed)


def model_sites(path: Path | str, n: int | None = None, seed: int = 0, structure: str = "bj") -> list[Site]:
    """Sites of the identified population: tau and kappa of each data set's
    `structure` model (the paper's BJ) in a ``tools/identify.py`` models file;
    flagged models (poorly determined tau) are left out; n of them at random."""
    from retherm.sysid import models_file  # not at the top: retherm.sysid imports scipy

    path = Path(path)
    try:
        mf = models_file.read(path)
    except models_file.ModelsFileError as exc:
        if exc.kind == models_file.JSON:
            raise SiteSourceError(f"{path}: not a models file of tools/identify.py (not JSON: {exc.cause})") from None
        raise SiteSourceError(str(exc)) from None  # cannot read models file: ...; not UTF-8 text (...)
    sites = []
    try:
        for m in mf.models(structure, include_flagged=False):
            sites.append(_check(m.name.removesuffix(".csv"), m.model.get("tau_ms"), m.model.get("kappa"), m.where))
    except models_file.ModelsFileError as exc:
        raise SiteSourceError(str(exc)) from None
    if not sites:
        raise SiteSourceError(f"{path}: no unflagged {structure} model to draw sites from")
    return _pick(sites, n, seed)
