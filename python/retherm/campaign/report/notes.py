"""Section 7: the notes (how the campaign ended, what its figures mean, what is left out) and the tables of the
true temperature (--sim), the faulted and repeated shots and the engine loops (over LCM)."""

from __future__ import annotations

import math

import numpy as np

from retherm import paper
from retherm.campaign.shot import CampaignShot
from retherm.campaign.store import Campaign

from .fmt import listed, num, plural, sig
from .render import Doc
from .tables import T2_HEAD, done_shots, partial_note, t2_row, true_stats

#: the figures a DONE shot may lack (NaN), listed per config
_NAN_FIGURES = ("t_rise_ms", "t99_ms", "t_ratio_pct", "t99_over_bound")
#: true-temperature misses described one by one at the most
_MISSES_SHOWN = 5
_ENGINE_HEAD = [
    "engine loop",
    "cycles",
    "latency p50 us",
    "p99 us",
    "max us",
    "missed periods",
    "host stalls (> 1 ms)",
    "dead time mean / p99 us",
    "real-time",
    "OA samples",
    "OA lost",
]


def _stall_item(camp: Campaign) -> str:
    """The host-stall repeats ("": none, and not over LCM)."""
    repeats = sum(s.attempts - 1 for s in camp.shots)
    rep = [s for s in camp.shots if s.attempts > 1]
    if camp.meta.get("mode") != "lcm" and not repeats:
        return ""
    told = all(s.stall_faults for s in rep)
    return (
        f"Host stalls: {plural(repeats, 'attempt')} stopped by a host stall (the probe silent beyond the"
        " OA timeout, or the loop late: the engine rightly turned the laser off) and repeated after a"
        " RESET; a shot's figures are of its last attempt."
        + (
            " Their reasons are listed below."
            if rep and told
            else ""
            if told
            else " shots.csv of this campaign keeps the number of attempts, not the reasons of the repeated"
            " ones (those are in the lcm-logger recordings)."
        )
    )


def _config_items(label: str, shots: list[CampaignShot], st, limit: float) -> list[str]:
    """A config's DONE shots with undefined figures, that never reached the aim, or above the limit."""
    items = []
    nan_cols = {k: sum(1 for s in done_shots(shots) if math.isnan(getattr(s.figures, k))) for k in _NAN_FIGURES}
    nan_cols = {k: v for k, v in nan_cols.items() if v}
    if nan_cols:
        items.append(
            f"{label}: DONE shots with undefined figures (NaN): "
            + ", ".join(f"{k} {v}" for k, v in nan_cols.items())
            + " (t_rise, t99, T_ratio: never reached; t99 / bound: P_lim cannot reach 99 % of the rise"
            " on that site, so the bound is infinite, or t99 never reached)."
        )
    if st.never_reached:
        items.append(
            f"{label}: **{st.never_reached} DONE shots never reached the aim**; they count as the"
            " worst t_rise (never) and are left out of Table 2's means."
        )
    if st.above_limit:
        items.append(f"{label}: **{st.above_limit} shots commanded more than P_lim = {limit:g} mW.**")
    return items


def _miss_text(s: CampaignShot) -> str:
    tail = "?"
    if s.true_temperature_c is not None and len(s.true_temperature_c) >= 50:
        tail = (
            f"true {float(np.mean(s.true_temperature_c[-50:])):.2f},"
            f" measured {float(np.mean(s.trace['temperature_c'][-50:])):.2f} degC"
        )
    return f"{s.site.name} aim {s.aim_c:g} ({tail} over the last 50 ms)"


def _true_miss_item(label: str, shots: list[CampaignShot]) -> str:
    """--sim: the DONE shots whose true temperature never covered 99 % of the rise ("": none)."""
    miss = [s for s in done_shots(shots) if s.true_figures is not None and math.isnan(s.true_figures.t99_ms)]
    if not miss:
        return ""
    return (
        f"{label}: in {len(miss)} DONE shots the **true** temperature never covered 99 % of the"
        " rise although the measured one did: "
        + "; ".join(_miss_text(s) for s in miss[:_MISSES_SHOWN])
        + (" ..." if len(miss) > _MISSES_SHOWN else "")
        + ". The engine holds the measured temperature at the"
        " aim; where the measurement is off (e.g. the calibration from noisy OA samples) the true"
        " temperature settles off the aim. Such shots count as never in the worst true t99 / bound."
    )


def _method_items(meta: dict) -> list[str]:
    """What M, t99 and the comparison with the paper's Table 2 are."""
    sim = meta.get("mode") == "sim"
    return [
        f"M (and the peak temperature) of a measured trace includes the probe's noise peaks (noise"
        f" {sig(meta.get('noise_c'))} degC per OA sample, averaged over the engine's window): the noise biases it"
        " upwards"
        + (" (compare the true-temperature Table 2 below)" if sim else "")
        + ". M_fit, the overshoot of the paper's 7th-order polynomial fit, is less sensitive to it."
        " M is relative to the absolute aim temperature, as in the paper.",
        "t99 is the first time the temperature covers 99 % of the rise from the start temperature to the"
        " aim; its bound is the time P_lim applied from loop start takes to do so on the site's true"
        " first-order response (kappa P (1 - exp(-t / tau))): no controller under the limit is faster, but a"
        " measured t99 can be below it by the noise.",
        f"The paper's Table 2 is of {paper.TABLE2_EXPERIMENTS} ex vivo experiments; the campaign's sites are "
        + ("simulated first-order sites" if sim else "the plant process's simulated first-order sites (over LCM)")
        + ": the comparison is of the controllers, not of the tissue.",
    ]


def _items(camp: Campaign, st_by: dict, limits: dict, notes: list[str]) -> list[str]:
    items = list(notes)
    n_fault = sum(1 for s in camp.shots if s.outcome != "DONE")
    items.append(
        f"{plural(n_fault, 'shot')} did not end DONE (listed below with their reasons)."
        if n_fault
        else "Every shot ended DONE."
    )
    if stall := _stall_item(camp):
        items.append(stall)
    for label, st in st_by.items():
        items += _config_items(label, camp.of(label), st, limits[label])
    if camp.meta.get("mode") == "sim":
        items += [t for label in st_by if (t := _true_miss_item(label, camp.of(label)))]
    return items + _method_items(camp.meta)


def _true_table(doc: Doc, camp: Campaign, st_by: dict, limits: dict) -> None:
    true = {lab: t for lab in st_by if (t := true_stats(camp.of(lab), limits[lab])) is not None}
    if not true:
        return
    doc.table(
        ["true temperature", *T2_HEAD],
        [t2_row(lab, t) for lab, t in true.items()],
        "--sim: Table 2 of the true site temperature (no probe noise), for comparison with the measured"
        " one of section 4",
    )
    partial_note(doc, true)


def _faults_table(doc: Doc, bad: list[CampaignShot]) -> None:
    shown, caption = listed(bad, "Shots that did not end DONE")
    doc.table(
        ["config", "site", "tau ms", "kappa", "aim degC", "outcome", "fault", "reason", "attempts"],
        [
            [
                s.config,
                s.site.name,
                num(s.site.tau_ms),
                num(s.site.kappa_c_per_mw, 3),
                f"{s.aim_c:g}",
                s.outcome,
                s.fault,
                s.reason or "-",
                str(s.attempts),
            ]
            for s in shown
        ],
        caption,
    )


def _repeats_table(doc: Doc, rep: list[CampaignShot]) -> None:
    shown, caption = listed(rep, "Shots repeated after host stalls")
    doc.table(
        ["config", "site", "aim degC", "attempts", "final outcome", "why the attempts were repeated"],
        [
            [
                s.config,
                s.site.name,
                f"{s.aim_c:g}",
                str(s.attempts),
                s.outcome,
                "; ".join(s.stall_faults) or "not recorded",
            ]
            for s in shown
        ],
        caption,
    )


def _engine_row(label: str, e: dict) -> list[str]:
    return [
        label,
        str(e.get("cycles", "?")),
        num(e.get("latency_p50_us"), 1),
        num(e.get("latency_p99_us"), 1),
        num(e.get("latency_max_us"), 1),
        str(e.get("missed_periods", "?")),
        f"{e.get('host_stalls', '?')} ({e.get('host_stalls_over_1ms', '?')})",
        f"{num(e.get('dead_time_mean_us', '?'), 0)} / {num(e.get('dead_time_p99_us', '?'), 0)}",
        "yes" if e.get("realtime") else "no",
        str(e.get("oa_samples", "?")),
        str(e.get("oa_lost", "?")),
    ]


def _engine_table(doc: Doc, eng: dict) -> None:
    doc.table(
        _ENGINE_HEAD,
        [_engine_row(label, e) for label, e in eng.items()],
        "Over LCM: each config's engines (one per site; the configs interleaved site by site, so that a burst of"
        " host stalls falls on all of them alike): counts summed, latencies the worst of the sites; host stalls"
        " = the wake-ups over 0.5 ms late (or missed periods) its engines reported",
    )


def notes_section(doc: Doc, camp: Campaign, st_by: dict, limits: dict, notes: list[str]) -> None:
    meta = camp.meta
    doc.h(2, "7. Notes")
    doc.ul(_items(camp, st_by, limits, notes))
    if meta.get("mode") == "sim":
        _true_table(doc, camp, st_by, limits)
    if bad := [s for s in camp.shots if s.outcome != "DONE"]:
        _faults_table(doc, bad)
    if rep := [s for s in camp.shots if s.attempts > 1]:
        _repeats_table(doc, rep)
    if eng := meta.get("engine") or {}:
        _engine_table(doc, eng)
