"""Section 4's thermal dose (docs/dose.md): per config and aim the dose at laser-off over the sites, its spread,
for dose-guided shots the share within the goal of the target and the time to reach it, and a figure of each
shot's dose against its site."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from retherm.campaign import stats
from retherm.campaign.store import Campaign

from .figures import _figure as new_figure
from .figures import _save, config_colors
from .fmt import num, sig
from .render import Doc

FIGURE = "fig_dose.png"
_HEAD = [
    "config",
    "aim °C",
    "DONE shots",
    "dose",
    "mean Omega",
    "CV",
    "min..max / mean",
    "target",
    "within ±15 % of it",
    "t_dose median / p99 ms",
]


def _has_dose(camp: Campaign) -> bool:
    """Whether the engine reported a dose (campaigns before it did have none)."""
    return any(math.isfinite(s.dose) for s in camp.shots)


def _row(r: dict) -> list[str]:
    guided = r["target"] > 0
    return [
        r["config"],
        num(r["aim_c"], 1),
        str(r["n"]),
        r["which"],
        sig(r["mean"], 4),
        f"{num(r['cv_pct'], 1)} %",
        f"{num(r['min_rel'])}..{num(r['max_rel'])}",
        sig(r["target"], 4) if guided else "none (fixed time)",
        f"{num(r['within_goal_pct'], 1)} % ({r['reached']} reached)" if guided else "",
        f"{num(r['t_dose_median_ms'], 0)} / {num(r['t_dose_p99_ms'], 0)}" if guided else "",
    ]


def _figure(camp: Campaign, path: Path, colors: dict[str, str]) -> Path | None:
    """Each DONE shot's dose at laser-off over its target (dose-guided) or its config's mean at that aim (fixed
    time), against the site's tau; the goal's band shaded."""
    rows = {(r["config"], r["aim_c"]): r for r in stats.dose_rows(camp.shots)}
    if not rows:
        return None
    fig = new_figure(figsize=(9, 4.2))
    ax = fig.subplots()
    ax.axhspan(1 - stats.DOSE_GOAL_REL, 1 + stats.DOSE_GOAL_REL, color="k", alpha=0.08, label="±15 %")
    ax.axhline(1.0, color="k", lw=0.8)
    for (label, aim), r in rows.items():
        done = [s for s in camp.of(label) if s.aim_c == aim and s.outcome == "DONE"]
        true = r["which"] == "true"
        ref = r["target"] if r["target"] > 0 else r["mean"]
        pts = [(s.site.tau_ms, (s.true_dose if true else s.dose) / ref) for s in done]
        pts = [(t, v) for t, v in pts if math.isfinite(v)]
        if not pts:
            continue
        t, v = np.asarray(pts).T
        what = f"target {sig(r['target'], 3)}" if r["target"] > 0 else "fixed time, / its mean"
        ax.plot(t, v, "o", ms=4, alpha=0.7, color=colors.get(label), label=f"{label}, {aim:g} °C ({what})")
    ax.set_xscale("log")
    ax.set_xlabel("site τ (ms)")
    ax.set_ylabel("dose at laser-off / target (or mean)")
    ax.legend(fontsize=7)
    return _save(fig, path)


def dose_section(doc: Doc, camp: Campaign, figdir: Path) -> list[Path]:
    """The dose table and figure (nothing for a campaign without doses); the figure paths written."""
    if not _has_dose(camp):
        return []
    doc.h(3, "The thermal dose at laser-off")
    rows = stats.dose_rows(camp.shots)
    truth = {r["which"] for r in rows}
    doc.p(
        "The Arrhenius integral Omega (docs/dose.md) at the step that turned the laser off, per config and aim over"
        " its DONE shots: "
        + (
            "the true dose, of the site's true temperature (the simulation's, or the plant's truth over LCM)"
            if truth == {"true"}
            else "the engine's measured dose (the true temperature is not known here)"
            if truth == {"measured"}
            else "the true dose where the site's true temperature is known, else the engine's"
        )
        + ". A dose-guided campaign (`--dose`) ends each shot at the target; a fixed-time one shows the spread"
        " that guidance would take out (`benchmarks/bench_dose.py` compares the two over the band)."
    )
    doc.table(_HEAD, [_row(r) for r in rows], "Thermal dose per config and aim")
    figdir.mkdir(exist_ok=True)
    path = _figure(camp, figdir / FIGURE, config_colors(camp.configs()))
    if path is None:
        return []
    doc.fig(path, "Each DONE shot's dose at laser-off over its target (or its config's mean), against the site's τ")
    return [path]
