"""A campaign's statistics: the paper's Table 2 per controller, and the worst case over sites.

Table 2 is the mean and standard deviation over the shots that ended DONE
(the paper's experiments); the worst case is taken over every site and aim,
because a patient is treated at every site, not at the mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from retherm import paper
from retherm.campaign.shot import CampaignShot

TABLE2_METRICS = ("t_rise_ms", "t_ratio_pct", "overshoot_pct", "m_fit_pct")


@dataclass(frozen=True)
class MeanStd:
    mean: float
    std: float
    n: int

    def __str__(self) -> str:
        return "n/a" if self.n == 0 else f"{self.mean:.2f} +- {self.std:.2f}"


@dataclass(frozen=True)
class WorstCase:
    """The worst shot of a config for one figure, and where it was."""

    value: float
    site: str
    tau_ms: float
    kappa_c_per_mw: float
    aim_c: float


@dataclass
class ConfigStats:
    config: str
    shots: int
    done: int
    faults: dict[str, int]  # fault name -> shots that ended in it
    stall_repeats: int  # attempts a host stall stopped (repeated)
    table2: dict[str, MeanStd]  # TABLE2_METRICS, measured temperature, DONE shots
    never_reached: int  # DONE shots whose temperature never reached the aim
    worst: dict[str, WorstCase]
    above_limit: int  # shots with a command above the power limit (must be 0)
    t99_over_bound: MeanStd


def _mean_std(x) -> MeanStd:
    x = np.asarray([v for v in x if math.isfinite(v)], dtype=float)
    if x.size == 0:
        return MeanStd(math.nan, math.nan, 0)
    return MeanStd(float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else 0.0, int(x.size))


def _worst(shots: list[CampaignShot], value, largest: bool = True, never=math.inf) -> WorstCase:
    best, where = None, None
    for s in shots:
        v = value(s)
        if not math.isfinite(v):
            v = never
        if math.isnan(v):
            continue
        if best is None or (v > best if largest else v < best):
            best, where = v, s
    if where is None:
        return WorstCase(math.nan, "", math.nan, math.nan, math.nan)
    return WorstCase(float(best), where.site.name, where.site.tau_ms, where.site.kappa_c_per_mw, where.aim_c)


def config_stats(shots: list[CampaignShot], power_max_mw: float) -> ConfigStats:
    """Table 2 and the worst cases of one config's shots."""
    if not shots:
        raise ValueError("no shots to summarise")
    done = [s for s in shots if s.outcome == "DONE"]
    faults: dict[str, int] = {}
    for s in shots:
        if s.outcome != "DONE":
            key = s.fault if s.outcome == "FAULT" else "stopped" if s.outcome == "STOPPED" else "rejected"
            faults[key] = faults.get(key, 0) + 1
    table2 = {k: _mean_std(getattr(s.figures, k) for s in done) for k in TABLE2_METRICS}
    worst = {
        # never reaching the aim is the worst rise of all (inf)
        "t_rise_ms": _worst(done, lambda s: s.figures.t_rise_ms),
        "t99_ms": _worst(done, lambda s: s.figures.t99_ms),
        "t99_over_bound": _worst(done, lambda s: s.figures.t99_over_bound),
        "overshoot_pct": _worst(done, lambda s: s.figures.overshoot_pct),
        "m_fit_pct": _worst(done, lambda s: s.figures.m_fit_pct),
        "peak_over_aim_c": _worst(done, lambda s: s.figures.peak_temperature_c - s.aim_c),
        "t_ratio_low_pct": _worst(done, lambda s: s.figures.t_ratio_pct, largest=False, never=0.0),
        "t_ratio_high_pct": _worst(done, lambda s: s.figures.t_ratio_pct, never=0.0),
        "peak_power_mw": _worst(shots, lambda s: s.figures.peak_power_mw, never=math.nan),
    }
    if any(s.true_figures is not None for s in done):
        worst["true_peak_over_aim_c"] = _worst(done, lambda s: s.true_figures.peak_temperature_c - s.aim_c)
        worst["true_t99_over_bound"] = _worst(done, lambda s: s.true_figures.t99_over_bound)
    return ConfigStats(
        config=shots[0].config,
        shots=len(shots),
        done=len(done),
        faults=faults,
        stall_repeats=sum(s.attempts - 1 for s in shots),
        table2=table2,
        never_reached=sum(1 for s in done if not math.isfinite(s.figures.t_rise_ms)),
        worst=worst,
        above_limit=sum(1 for s in shots if s.figures.peak_power_mw > power_max_mw),
        t99_over_bound=_mean_std(s.figures.t99_over_bound for s in done),
    )


def paper_table2() -> dict[str, MeanStd]:
    """The paper's Table 2 (its 122 experiments, paper.TABLE2_EXPERIMENTS) in the same form."""
    return {k: MeanStd(*paper.TABLE2[k], paper.TABLE2_EXPERIMENTS) for k in TABLE2_METRICS}


def format_table2(stats: list[ConfigStats]) -> str:
    """Table 2 of every config beside the paper's, as text."""
    head = f"{'':<28} {'shots':>11} {'t_rise ms':>16} {'T_ratio %':>16} {'M %':>16} {'M_fit %':>16}"
    rows = [head]
    p = paper_table2()
    figures = " ".join(f"{str(p[k]):>16}" for k in TABLE2_METRICS)
    rows.append(f"{'paper (experiments)':<28} {paper.TABLE2_EXPERIMENTS:>11} " + figures)
    for st in stats:
        rows.append(
            f"{st.config:<28} {f'{st.done}/{st.shots}':>11} "
            + " ".join(f"{str(st.table2[k]):>16}" for k in TABLE2_METRICS)
        )
    return "\n".join(rows)


def format_worst(stats: list[ConfigStats]) -> str:
    """The worst case over sites of every config, as text."""
    rows = [
        f"{'':<28} {'rise ms':>8} {'t99 ms':>7} {'t99/bnd':>7} {'M %':>6} {'M_fit %':>7} {'over degC':>9}"
        f" {'T_ratio %':>13} {'Pmax mW':>7} {'>limit':>6} {'faults':>6} {'stalls':>6}"
    ]
    for st in stats:

        def f(key, width, prec=1, w=st.worst):
            v = w[key].value
            return f"{v:{width}.{prec}f}" if math.isfinite(v) else f"{'never':>{width}}"

        rows.append(
            f"{st.config:<28} {f('t_rise_ms', 8)} {f('t99_ms', 7)} {f('t99_over_bound', 7, 2)}"
            f" {f('overshoot_pct', 6)} {f('m_fit_pct', 7)} {f('peak_over_aim_c', 9, 2)}"
            f" {st.worst['t_ratio_low_pct'].value:6.1f}-{st.worst['t_ratio_high_pct'].value:<6.1f}"
            f" {f('peak_power_mw', 7)} {st.above_limit:>6} {sum(st.faults.values()):>6} {st.stall_repeats:>6}"
        )
    return "\n".join(rows)


#: a dose-guided shot's true dose counts as on target within this fraction of it (issue 20's goal)
DOSE_GOAL_REL = 0.15


def dose_rows(shots: list[CampaignShot]) -> list[dict]:
    """Per config and aim, the thermal dose of the shots that ended DONE: the engine's (measured) mean and the
    true one's (the simulated site's, or over LCM the plant's truth) mean, spread (CV, min and max over the
    mean) and, for dose-guided shots, the share within DOSE_GOAL_REL of the target. The true dose where it is
    known, else the measured one."""
    rows = []
    for label in dict.fromkeys(s.config for s in shots):
        for aim in sorted({s.aim_c for s in shots if s.config == label}):
            done = [s for s in shots if s.config == label and s.aim_c == aim and s.outcome == "DONE"]
            measured = np.asarray([s.dose for s in done if math.isfinite(s.dose)], dtype=float)
            true = np.asarray([s.true_dose for s in done if math.isfinite(s.true_dose)], dtype=float)
            judged, which = (true, "true") if true.size else (measured, "measured")
            if judged.size == 0:
                continue
            mean = float(judged.mean())
            target = max((s.dose_target for s in done), default=0.0)
            t_dose = np.asarray([s.t_dose_ms for s in done if s.dose_reached and math.isfinite(s.t_dose_ms)])
            on_target = np.abs(judged / target - 1.0) <= DOSE_GOAL_REL if target > 0 else None
            rows.append(
                {
                    "config": label,
                    "aim_c": aim,
                    "n": int(judged.size),
                    "which": which,
                    "measured_mean": float(measured.mean()) if measured.size else math.nan,
                    "mean": mean,
                    "cv_pct": float(judged.std() / mean * 100.0) if mean > 0 else math.nan,
                    "min_rel": float(judged.min() / mean) if mean > 0 else math.nan,
                    "max_rel": float(judged.max() / mean) if mean > 0 else math.nan,
                    "target": target,
                    "within_goal_pct": float(np.mean(on_target) * 100.0) if on_target is not None else math.nan,
                    "reached": sum(s.dose_reached for s in done),
                    "t_dose_median_ms": float(np.median(t_dose)) if t_dose.size else math.nan,
                    "t_dose_p99_ms": float(np.percentile(t_dose, 99)) if t_dose.size else math.nan,
                }
            )
    return rows


def format_dose(shots: list[CampaignShot]) -> str:
    """dose_rows as text."""
    rows = dose_rows(shots)
    out = [f"{'config':<20} {'aim':>5} {'shots':>5}  {'dose (which)':>20} {'CV':>7} {'min..max of mean':>17}  target"]
    for r in rows:
        tail = (
            f"{r['target']:.4g}: {r['within_goal_pct']:.1f} % within +-{DOSE_GOAL_REL * 100:.0f} %,"
            f" {r['reached']} reached (t_dose median {r['t_dose_median_ms']:.0f}, p99 {r['t_dose_p99_ms']:.0f} ms)"
            if r["target"] > 0
            else "- (fixed-time)"
        )
        out.append(
            f"{r['config']:<20} {r['aim_c']:5g} {r['n']:5d}  {r['mean']:12.4g} ({r['which']:>8}) {r['cv_pct']:6.1f}%"
            f" {r['min_rel']:8.2f}..{r['max_rel']:<7.2f}  {tail}"
        )
    return "\n".join(out)
