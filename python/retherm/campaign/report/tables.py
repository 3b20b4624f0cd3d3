"""Sections 2 and 4: Table 1 (the identification or the treated sites) and Table 2 (the shots' figures), each
beside the paper's, with the worst cases over sites and aims, the power limit and how the shots ended."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from retherm import paper
from retherm.campaign import stats
from retherm.campaign.shot import CampaignShot
from retherm.campaign.store import Campaign

from .fmt import fault_text, num, plural, rel_repo, warn_count
from .inputs import Identification
from .render import Doc

T2_HEAD = ["shots (DONE/all)", "t_rise ms", "T_ratio %", "M %", "M_fit %"]
_WORST = (
    ("t_rise_ms", "t_rise (ms)", 1),
    ("t99_ms", "t99: 99 % of the rise (ms)", 1),
    ("t99_over_bound", "t99 / bound", 2),
    ("overshoot_pct", "M (%)", 2),
    ("m_fit_pct", "M_fit (%)", 2),
    ("peak_over_aim_c", "peak above the aim (degC)", 2),
    ("t_ratio_low_pct", "lowest T_ratio (%)", 2),
    ("t_ratio_high_pct", "highest T_ratio (%)", 2),
    ("peak_power_mw", "peak power (mW)", 1),
    ("true_peak_over_aim_c", "true peak above the aim (degC)", 2),
    ("true_t99_over_bound", "true t99 / bound", 2),
)
_TABLE1_HEAD = ["mean +- std", "paper [min, max]", "paper mean +- std"]


def treated_sites(camp: Campaign) -> dict:
    """site index -> Site of the sites the campaign's shots treated."""
    return {s.site_index: s.site for s in camp.shots}


def done_shots(shots: list[CampaignShot]) -> list[CampaignShot]:
    return [s for s in shots if s.outcome == "DONE"]


# --------------------------------------------------------------------------------------------------
# Table 1


def _stat(x) -> dict | None:
    x = np.asarray(x, dtype=float)
    if not x.size:
        return None
    return {
        "min": float(x.min()),
        "max": float(x.max()),
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
    }


def _site_stats(camp: Campaign) -> dict:
    sites = treated_sites(camp) or {i: SimpleNamespace(**s) for i, s in enumerate(camp.meta.get("sites", []))}
    return {
        "n": len(sites),
        "tau_ms": _stat([s.tau_ms for s in sites.values()]),
        "kappa": _stat([s.kappa_c_per_mw for s in sites.values()]),
    }


def _table1_row(name: str, s: dict | None, p: tuple, nd: int = 2) -> list[str]:
    """A row of Table 1: the statistics s (min, max, mean, std; None or no min: "-") beside the paper's p."""
    if s is None or s.get("min") is None:
        mine = ["-", "-"]
    else:
        mine = [f"[{s['min']:.{nd}f}, {s['max']:.{nd}f}]", f"{s['mean']:.{nd}f} +- {s['std']:.{nd}f}"]
    return [name, *mine, f"[{p[0]:.2f}, {p[1]:.2f}]", f"{p[2]:.2f} +- {p[3]:.2f}"]


def _identification_table1(doc: Doc, ident: Identification) -> None:
    from retherm.sysid.population import PAPER_CORRELATION, PAPER_TABLE1

    s = ident.summary
    doc.p(
        f"Identification: `{rel_repo(ident.path)}` (sha256 `{ident.sha256}`), the chosen"
        f" {ident.structure.upper()} model of each data set: {s.get('n', '?')} models in the table,"
        f" {s.get('n_excluded', '?')} excluded (flagged: poorly determined tau, or undefined),"
        f" {ident.failed} data sets failed. Beside the paper's Table 1 ({paper.TABLE1_SETS} BJ models)."
    )
    doc.table(
        ["", "identified [min, max]", *_TABLE1_HEAD],
        [
            _table1_row("BFR %", s.get("bfr"), PAPER_TABLE1["bfr"]),
            _table1_row("tau ms", s.get("tau_ms"), PAPER_TABLE1["tau_ms"]),
            _table1_row("kappa degC/mW", s.get("kappa"), PAPER_TABLE1["kappa"]),
        ],
        "Table 1 of the identification beside the paper's",
    )
    c = ident.correlation
    p = PAPER_CORRELATION
    if c.get("slope_per_s") is None:
        doc.p(f"The models file has no fitted correlation ({c.get('note', 'none')}).")
        return
    doc.table(
        ["", "slope degC/(mW s)", "intercept degC/mW", "band degC/mW", "n"],
        [
            [
                f"identified ({c.get('method', '?')})",
                num(c["slope_per_s"]),
                num(c["intercept"], 3),
                num(c["band"], 3),
                str(c.get("n", "?")),
            ],
            ["paper, Eq. 4", num(p["slope_per_s"]), num(p["intercept"], 3), num(p["band"], 3), str(paper.TABLE1_SETS)],
        ],
        "The tau-kappa correlation kappa = slope tau_s + intercept +- band",
    )


def table1_section(doc: Doc, camp: Campaign, ident: Identification | None) -> None:
    from retherm.sysid.population import PAPER_TABLE1

    doc.h(2, "2. Table 1: the sites")
    meta = camp.meta
    if ident is not None:
        _identification_table1(doc, ident)
    else:
        doc.p(
            "No identification was given (campaign.json `models` is null and the report was not given"
            f" `--models`): the table is of the treated sites, beside the paper's Table 1 ({paper.TABLE1_SETS}"
            " BJ models)."
        )
    ss = _site_stats(camp)
    doc.p(
        f"The treated sites: {ss['n']}, from {meta.get('site_source', '?')}"
        + (
            " (every one drawn from the identification's unflagged BJ models)."
            if str(meta.get("site_source", "")).startswith("models")
            else "."
        )
    )
    doc.table(
        ["", "treated sites [min, max]", *_TABLE1_HEAD],
        [
            _table1_row("tau ms", ss["tau_ms"], PAPER_TABLE1["tau_ms"]),
            _table1_row("kappa degC/mW", ss["kappa"], PAPER_TABLE1["kappa"], 3),
        ],
        "The sites this campaign treated beside the paper's Table 1",
    )


# --------------------------------------------------------------------------------------------------
# Table 2 and the worst cases


def t2_row(name: str, st: stats.ConfigStats) -> list[str]:
    return [name, f"{st.done}/{st.shots}", *(str(st.table2[k]) for k in stats.TABLE2_METRICS)]


def true_stats(shots: list[CampaignShot], limit: float) -> stats.ConfigStats | None:
    true = [replace(s, figures=s.true_figures) for s in shots if s.true_figures is not None]
    return stats.config_stats(true, limit) if true else None


def partial_note(doc: Doc, st_by: dict[str, stats.ConfigStats]) -> None:
    partial = [
        f"{label}: {k} over {st.table2[k].n} of {st.done}"
        for label, st in st_by.items()
        for k in stats.TABLE2_METRICS
        if st.table2[k].n < st.done
    ]
    if partial:
        doc.p(
            "Not every DONE shot has every figure (a shot that never reached its aim has no t_rise nor T_ratio):"
            " " + "; ".join(partial) + "."
        )


def _table2_overall(doc: Doc, st_by: dict[str, stats.ConfigStats]) -> None:
    ptab = stats.paper_table2()
    n_paper = paper.TABLE2_EXPERIMENTS
    rows = [[f"paper ({n_paper} experiments)", str(n_paper), *(str(ptab[k]) for k in stats.TABLE2_METRICS)]]
    rows += [t2_row(label, st) for label, st in st_by.items()]
    doc.table(
        ["", *T2_HEAD],
        rows,
        "Table 2: mean +- std over the shots that ended DONE, measured temperature"
        " (what the engine saw, as in the paper's experiments), every aim",
    )
    partial_note(doc, st_by)


def _table2_per_aim(doc: Doc, camp: Campaign, st_by: dict, limits: dict[str, float]) -> None:
    aims = sorted({s.aim_c for s in camp.shots})
    rows = []
    for label in st_by:
        for a in aims:
            sub = [s for s in camp.of(label) if s.aim_c == a]
            if sub:
                row = t2_row(label, stats.config_stats(sub, limits[label]))
                rows.append([row[0], f"{a:g}", *row[1:]])
    doc.table(["", "aim degC", *T2_HEAD], rows, "Table 2 per aim (the paper gives its figures over all aims only)")


def _power_limit_table(doc: Doc, camp: Campaign, st_by: dict, limits: dict[str, float]) -> None:
    rows = []
    for label, st in st_by.items():
        shots = camp.of(label)
        t99 = stats._mean_std(s.figures.t99_ms for s in done_shots(shots))
        at_lim = sum(1 for s in shots if s.figures.time_at_limit_ms > 0)
        peak = max((s.figures.peak_power_mw for s in shots if math.isfinite(s.figures.peak_power_mw)), default=math.nan)
        rows.append(
            [
                label,
                str(t99),
                str(st.t99_over_bound),
                f"{at_lim}/{len(shots)}",
                num(peak, 1),
                num(limits[label], 1),
                warn_count(st.above_limit),
            ]
        )
    doc.table(
        ["", "t99 ms", "t99 / bound", "shots at P_lim", "peak power mW", "P_lim mW", "shots above P_lim (must be 0)"],
        rows,
        "The time to 99 % of the rise against the site's physical bound (P_lim from loop start on the true"
        " first-order site), and the power limit, DONE shots (the power columns: every shot)",
    )


def _worst_value(key: str, value: float, prec: int) -> str:
    if key.startswith("t_ratio") and value == 0.0:
        return "never reached"
    return num(value, prec, "n/a") if math.isfinite(value) or math.isnan(value) else "never"


def _worst_tables(doc: Doc, st_by: dict[str, stats.ConfigStats]) -> None:
    doc.h(3, "Worst case over sites and aims")
    for label, st in st_by.items():
        rows = []
        for key, name, prec in _WORST:
            w = st.worst.get(key)
            if w is None:
                continue
            value = _worst_value(key, w.value, prec)
            rows.append([name, value, w.site or "-", num(w.tau_ms, 2), num(w.kappa_c_per_mw, 3), num(w.aim_c, 0)])
        doc.table(
            ["", "worst", "site", "tau ms", "kappa degC/mW", "aim degC"],
            rows,
            f"{label}: the worst DONE shot of each figure (peak power: of every shot) and where it was",
        )


def _outcome_table(doc: Doc, camp: Campaign, st_by: dict[str, stats.ConfigStats]) -> None:
    rows = []
    for label, st in st_by.items():
        repeated = sum(1 for s in camp.of(label) if s.attempts > 1)
        rows.append(
            [
                label,
                str(st.shots),
                str(st.done),
                fault_text(st.faults),
                f"{st.stall_repeats} ({plural(repeated, 'shot')})",
                str(st.never_reached),
                warn_count(st.above_limit),
            ]
        )
    doc.table(
        [
            "",
            "shots",
            "DONE",
            "faults (final outcome)",
            "host-stall repeats",
            "DONE, never reached the aim",
            "above P_lim",
        ],
        rows,
        "How the shots ended",
    )


def table2_section(doc: Doc, camp: Campaign, st_by: dict[str, stats.ConfigStats], limits: dict[str, float]) -> None:
    doc.h(2, "4. Table 2, the worst cases and the power limit")
    if not st_by:
        doc.p("**The campaign has no shots.**")
        return
    _table2_overall(doc, st_by)
    _table2_per_aim(doc, camp, st_by, limits)
    _power_limit_table(doc, camp, st_by, limits)
    _worst_tables(doc, st_by)
    _outcome_table(doc, camp, st_by)
