"""How the report writes numbers, durations, counts and paths in its text and tables."""

from __future__ import annotations

import math
from pathlib import Path

from retherm import paper
from retherm.locations import output_root

#: shots listed at most in a table of faults or repeats
MAX_LISTED = 40


def num(v, prec: int = 2, never: str = "n/a") -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(v):
        return never
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.{prec}f}"


def sig(v, digits: int = 5) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    return f"{v:.{digits}g}" if math.isfinite(v) else num(v)


def sig_list(v, digits: int = 5) -> str:
    return "[" + ", ".join(sig(x, digits) for x in v) + "]"


def ms_text(v) -> str:
    return f"{v:.1f} ms" if math.isfinite(v) else "never" if math.isnan(v) else "inf"


def plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def warn_count(n: int) -> str:
    """A count that must be 0: in bold when it is not."""
    return str(n) if not n else f"**{n}**"


def fault_text(faults: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(faults.items())) if faults else "none"


def listed(items: list, caption: str) -> tuple[list, str]:
    """The first MAX_LISTED items and the caption of their table, saying so when there are more."""
    more = f" (the first {MAX_LISTED} of {len(items)})" if len(items) > MAX_LISTED else ""
    return items[:MAX_LISTED], caption + more


def rel_repo(path: str | Path) -> str:
    """`path` relative to the checkout (outside one: to the current directory) when inside it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(output_root().resolve()))
    except (ValueError, OSError):
        return str(p)


def paper_band_text() -> str:
    """The paper's band in words (Table 1's tau range, Eq. 4 clipped to Table 1's kappa range)."""
    (tau_lo, tau_hi), (k_lo, k_hi) = paper.TAU_BAND_MS, paper.KAPPA_BAND_C_PER_MW
    c = paper.CORRELATION
    return (
        f"tau in [{tau_lo:g}, {tau_hi:g}] ms, kappa = {c['slope_c_per_mw_s']:g} tau_s + {c['intercept_c_per_mw']:g}"
        f" +- {c['band_c_per_mw']:g} clipped to [{k_lo:g}, {k_hi:g}] degC/mW"
    )
