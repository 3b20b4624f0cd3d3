"""Section 6: the campaign's own engine logs as identification data, judged against the sites it treated."""

from __future__ import annotations

from pathlib import Path

from retherm.campaign.store import Campaign

from .fmt import num
from .render import Doc

_FIT_HEAD = [
    "config",
    "structure",
    "shots",
    "flagged",
    "tau |err| median %",
    "p90 %",
    "bias %",
    "kappa |err| median %",
    "p90 %",
    "bias %",
]


def _fit_row(r: dict) -> list:
    return [
        r["config"],
        r["structure"].upper(),
        r["shots"],
        r["flagged"],
        num(r["tau_median_abs_pct"]),
        num(r["tau_p90_abs_pct"]),
        f"{r['tau_bias_pct']:+.2f}",
        num(r["kappa_median_abs_pct"]),
        num(r["kappa_p90_abs_pct"]),
        f"{r['kappa_bias_pct']:+.2f}",
    ]


def _log_figures(doc: Doc, ident, labels: list[str], figdir: Path, made: list) -> None:
    """Like the paper's Figs. 3 and 4: the data sets of the first config with some, the first models' outputs."""
    from retherm.sysid.plots import plot_data, plot_validation

    first = next((lab for lab in labels if ident.datasets.get(lab)), None)
    if first:
        p = plot_data(ident.datasets[first], figdir / "fig_log_data.png")
        made.append(p)
        doc.fig(p, f"Like the paper's Fig. 3: the data sets of {first}'s shots from its log (power, rise)")
    if ident.examples:
        pairs = [(ds, m) for _lab, ds, m in ident.examples[:3]]
        p = plot_validation(pairs, figdir / "fig_log_validation.png")
        made.append(p)
        doc.fig(p, "Like the paper's Fig. 4: measured rise and the BJ model's simulated output of the first shots")


def log_identification_section(
    doc: Doc, camp: Campaign, cdir: Path, figdir: Path, made: list, notes: list[str]
) -> None:
    """Section 6: the campaign's own logs as identification data, against the sites it treated."""
    from retherm.campaign.lcm_runner import log_files
    from retherm.campaign.log_identification import identify_campaign_logs

    doc.h(2, "6. Identification from the campaign's own logs")

    labels = [lab for lab in camp.configs() if log_files(cdir, lab)]
    if camp.meta.get("mode") != "lcm" or not labels:
        doc.p(
            "A simulated campaign (or one without its lcm/ logs) has no engine logs to identify from;"
            " `benchmarks/bench_closed_loop_id.py` measures the same on simulated shots."
        )
        return
    try:
        ident = identify_campaign_logs(cdir, ("bj",), labels, keep=3)
    except Exception as exc:  # noqa: BLE001 - a damaged log must not cost the rest of the report
        doc.p(f"The logs could not be identified: {type(exc).__name__}: {exc}")
        notes.append(f"Identification from the logs failed: {exc}")
        return
    doc.p(
        "Every finished shot in `lcm/<config>/<site>.lcmlog` becomes a data set (`retherm.sysid.lcmlog`: the commanded"
        " power and the measured rise from loop start, each trace cross-checked against its AOM commands);"
        " a Box-Jenkins model (nb = 2, nk = 1, the paper's) of each is compared with the site the shot treated."
        " These are closed-loop data (docs/sysid.md). Rerun: `python -m retherm.campaign.log_identification"
        f" {cdir}` (all four structures)."
    )
    doc.ul([f"{lab}: {text}" for lab, text in ident.read_summary.items()])
    doc.table(
        _FIT_HEAD,
        [_fit_row(r) for r in ident.summary()],
        "Identified tau and kappa of each shot against the true site (unflagged models; bias: median signed error)",
    )
    _log_figures(doc, ident, labels, figdir, made)
