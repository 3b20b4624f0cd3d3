"""The sites a campaign treats: from the paper's band, a truth file or identified models.

A site is a first-order thermal response (tau_ms, kappa_c_per_mw) with a name
that says where it came from. Every source is drawn reproducibly from a seed.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retherm import paper


class SiteSourceError(ValueError):
    """A truth or models file that cannot give sites; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Site:
    name: str
    tau_ms: float
    kappa_c_per_mw: float


def _check(name: str, tau_ms: float, kappa: float, where: str) -> Site:
    if not (math.isfinite(tau_ms) and tau_ms > 0 and math.isfinite(kappa) and kappa > 0):
        raise SiteSourceError(f"{where}: site {name!r} has tau_ms {tau_ms} and kappa {kappa}; both must be finite > 0")
    return Site(name, float(tau_ms), float(kappa))


def paper_band_sites(n: int, seed: int) -> list[Site]:
    """n sites drawn over the paper's band: tau uniform over Table 1's range,
    kappa from Eq. 4 (kappa = 17.33 tau + 0.36) plus a uniform offset within
    its +-0.2 band, clipped to Table 1's kappa range."""
    if n < 1:
        raise ValueError(f"the number of sites must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    lo, hi = paper.TAU_BAND_MS
    k_lo, k_hi = paper.KAPPA_BAND_C_PER_MW
    c = paper.CORRELATION
    tau = rng.uniform(lo, hi, n)
    kappa = np.clip(
        c["slope_c_per_mw_s"] * tau * 1e-3
        + c["intercept_c_per_mw"]
        + rng.uniform(-c["band_c_per_mw"], c["band_c_per_mw"], n),
        k_lo,
        k_hi,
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
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise SiteSourceError(f"{path}: cannot read truth file: {exc}") from exc
    if not rows or not {"tau_ms", "kappa"} <= set(rows[0]):
        raise SiteSourceError(f"{path}: a truth file needs the columns tau_ms and kappa (and optionally name)")
    sites = []
    for i, r in enumerate(rows):
        name = (r.get("name") or f"row{i + 1}").removesuffix(".csv")
        try:
            sites.append(_check(name, float(r["tau_ms"]), float(r["kappa"]), f"{path}, line {i + 2}"))
        except ValueError as exc:
            raise SiteSourceError(f"{path}, line {i + 2}: {exc}") from exc
    return _pick(sites, n, seed)


def model_sites(path: Path | str, n: int | None = None, seed: int = 0, structure: str = "bj") -> list[Site]:
    """Sites of the identified population: tau and kappa of each data set's
    `structure` model (the paper's BJ) in a ``tools/identify.py`` models file;
    flagged models (poorly determined tau) are left out; n of them at random."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
        sets = doc["datasets"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SiteSourceError(f"{path}: not a models file of tools/identify.py ({exc})") from exc
    sites = []
    for s in sets:
        m = (s.get("models") or {}).get(structure)
        if not m or m.get("flags"):
            continue
        sites.append(_check(str(s.get("name", "?")).removesuffix(".csv"), m["tau_ms"], m["kappa"], str(path)))
    if not sites:
        raise SiteSourceError(f"{path}: no unflagged {structure} model to draw sites from")
    return _pick(sites, n, seed)
