"""Section 5: the figures of the campaign (matplotlib on its own Agg canvas, PNG in ``<dir>/figures/``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from retherm import paper
from retherm.campaign import stats
from retherm.campaign.shot import CampaignShot
from retherm.campaign.store import Campaign

from .fmt import ms_text
from .inputs import Identification
from .render import Doc
from .tables import done_shots, treated_sites

#: the figures the report writes to <dir>/figures/ (a rebuild removes those it no longer makes)
FIGURE_FILES = (
    "fig_log_data.png",
    "fig_log_validation.png",
    "fig_sites.png",
    "fig_population.png",
    "fig_correlation.png",
    "fig_representative.png",
    "fig_power_limit.png",
    "fig_t99_bound.png",
    "fig_box.png",
    "fig_dose.png",
)
DPI = 110
_CYCLE = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]


def _figure(**kw):
    """A figure on its own Agg canvas: no pyplot, no global backend, headless."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(layout="constrained", **kw)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    return path


def config_colors(labels) -> dict[str, str]:
    return {lab: _CYCLE[i % len(_CYCLE)] for i, lab in enumerate(labels)}


def _has_true(camp: Campaign) -> bool:
    """Whether the campaign's shots know the true site temperature (--sim)."""
    return any(s.true_temperature_c is not None for s in camp.shots)


def _nearest_picks(camp: Campaign) -> list[tuple[int, float, tuple]]:
    """Per Fig. 8 site: the treated site nearest in (tau, kappa) over the band's widths, at the nearest aim."""
    sites = treated_sites(camp)
    aims = sorted({s.aim_c for s in camp.shots})
    if not sites:
        return []
    tw = paper.TAU_BAND_MS[1] - paper.TAU_BAND_MS[0]
    kw = paper.KAPPA_BAND_C_PER_MW[1] - paper.KAPPA_BAND_C_PER_MW[0]
    picks = []
    for tau, kap, aim in paper.FIG8_SITES:
        i = min(sites, key=lambda j: ((sites[j].tau_ms - tau) / tw) ** 2 + ((sites[j].kappa_c_per_mw - kap) / kw) ** 2)
        a = min(aims, key=lambda x: abs(x - aim))
        if all((i, a) != (p[0], p[1]) for p in picks):
            picks.append((i, a, (tau, kap, aim)))
    return picks


# --------------------------------------------------------------------------------------------------
# the shot figures: temperature over power, a column per site or config


def _shot_axes(n_cols: int, width_in: float):
    """A figure of n_cols columns of (temperature, power) axes sharing time."""
    fig = _figure(figsize=(width_in * n_cols + 0.6, 6.2))
    return fig, np.asarray(fig.subplots(2, n_cols, sharex=True, squeeze=False))


def _plot_shot(ax_t, ax_p, s: CampaignShot, color: str, label: str, true_too: bool) -> bool:
    tr = s.trace
    if not tr or "t_ms" not in tr or len(tr["t_ms"]) == 0:
        return False
    t = np.asarray(tr["t_ms"], dtype=float)
    ax_t.plot(t, tr["temperature_c"], "-", lw=0.8, color=color, label=label)
    if true_too and s.true_temperature_c is not None and len(s.true_temperature_c) == len(t):
        ax_t.plot(t, s.true_temperature_c, "--", lw=1.2, color=color, alpha=0.9)
    ax_p.step(t, tr["power_mw"], where="post", lw=0.9, color=color)
    return True


def _true_legend(ax_t) -> None:
    ax_t.plot([], [], "--", color="gray", lw=1.2, label="true temperature")


def _label_shot_axes(ax_t, ax_p, col: int) -> None:
    ax_p.set_xlabel("time from loop start (ms)")
    if col == 0:
        ax_t.set_ylabel("temperature (°C)")
        ax_p.set_ylabel("commanded power (mW)")


def _representative_column(ax_t, ax_p, camp: Campaign, pick: tuple, limits: dict, colors: dict) -> bool:
    """Every config's shot at one picked site and aim; whether a trace was drawn."""
    i, aim, (ptau, pkap, paim) = pick
    true_too = _has_true(camp)
    site, drew = None, False
    for label in camp.configs():
        s = next((x for x in camp.of(label) if x.site_index == i and x.aim_c == aim), None)
        if s is None:
            continue
        site = s.site
        drew |= _plot_shot(ax_t, ax_p, s, colors[label], label, true_too)
    ax_t.axhline(aim, ls=":", color="k", lw=1, label=f"aim {aim:g} °C")
    if true_too:
        _true_legend(ax_t)
    for lim in sorted(set(limits.values())):
        ax_p.axhline(lim, ls=":", color="tab:red", lw=1, label=f"P_lim {lim:g} mW")
    if site is not None:
        ax_t.set_title(
            f"{site.name}: τ {site.tau_ms:.1f} ms, κ {site.kappa_c_per_mw:.3f}, aim {aim:g} °C\n"
            f"(Fig. 8: τ {ptau:g}, κ {pkap:g}, aim {paim:g})",
            fontsize=9,
        )
    return drew


def fig_representative(camp: Campaign, out: Path, limits: dict, colors: dict) -> tuple[Path | None, str]:
    picks = _nearest_picks(camp)
    if not picks:
        return None, ""
    fig, axes = _shot_axes(len(picks), 4.0)
    drew = False
    for col, pick in enumerate(picks):
        ax_t, ax_p = axes[0, col], axes[1, col]
        drew |= _representative_column(ax_t, ax_p, camp, pick, limits, colors)
        _label_shot_axes(ax_t, ax_p, col)
        ax_t.legend(fontsize=7, loc="lower right")
        ax_p.legend(fontsize=7, loc="upper right")
    if not drew:
        return None, ""
    path = _save(fig, out / "fig_representative.png")
    cap = (
        "Like the paper's Figs. 8 and 9: temperature (top; measured as the engine saw it"
        + (", the true site temperature dashed" if _has_true(camp) else "")
        + ") and commanded power (bottom) of each"
        " config at the treated sites nearest to the paper's three Fig. 8 sites, at the nearest aim"
    )
    return path, cap


def _at_limit(shots: list[CampaignShot]) -> list[CampaignShot]:
    """The DONE shots commanded at the power limit."""
    return [s for s in done_shots(shots) if s.figures.time_at_limit_ms > 0]


def _slow_at_limit(shots: list[CampaignShot], n: int = 3) -> list[CampaignShot]:
    """The n DONE shots commanded at the power limit that were slowest to 99 % of the rise (never: slowest)."""

    def key(s):
        v = s.figures.t99_ms
        return math.inf if math.isnan(v) else v

    return sorted(_at_limit(shots), key=key, reverse=True)[:n]


def _power_limit_column(ax_t, ax_p, shots: list[CampaignShot], true_too: bool) -> None:
    """The chosen shots of one config, each with its aim and its site's physical bound."""
    cyc = _CYCLE[:3]
    for k, s in enumerate(shots):
        f = s.figures
        _plot_shot(
            ax_t,
            ax_p,
            s,
            cyc[k],
            f"{s.site.name} (τ {s.site.tau_ms:.1f}, κ {s.site.kappa_c_per_mw:.2f})"
            f" aim {s.aim_c:g}: t99 {ms_text(f.t99_ms)}, bound {ms_text(f.bound_ms)},"
            f" {f.time_at_limit_ms:g} ms at P_lim",
            true_too,
        )
        ax_t.axhline(s.aim_c, ls=":", color=cyc[k], lw=1)
        if math.isfinite(f.bound_ms):
            ax_t.axvline(f.bound_ms, ls="-.", color=cyc[k], lw=0.8)


def fig_power_limit(camp: Campaign, out: Path, limits: dict) -> tuple[Path | None, str, dict]:
    chosen = {label: _slow_at_limit(camp.of(label)) for label in camp.configs()}
    counts = {label: len(_at_limit(camp.of(label))) for label in camp.configs()}
    labels = [lab for lab, v in chosen.items() if v]
    if not labels:
        return None, "", counts
    fig, axes = _shot_axes(len(labels), 4.4)
    true_too = _has_true(camp)
    for col, label in enumerate(labels):
        ax_t, ax_p = axes[0, col], axes[1, col]
        _power_limit_column(ax_t, ax_p, chosen[label], true_too)
        ax_p.axhline(limits[label], ls=":", color="tab:red", lw=1, label=f"P_lim {limits[label]:g} mW")
        if true_too:
            _true_legend(ax_t)
        ax_t.set_title(f"{label}: the slowest of {counts[label]} DONE shots that reach P_lim", fontsize=9)
        ax_t.legend(fontsize=6.5, loc="lower right")
        ax_p.legend(fontsize=7, loc="upper right")
        _label_shot_axes(ax_t, ax_p, col)
    slowest = [s.figures.t99_ms for v in chosen.values() for s in v if math.isfinite(s.figures.t99_ms)]
    xmax = None
    if slowest and len(slowest) == sum(len(v) for v in chosen.values()):
        xmax = max(40.0, 3.0 * max(slowest))  # the rise and the start of the hold
        axes[1, 0].set_xlim(-3, xmax)
    path = _save(fig, out / "fig_power_limit.png")
    cap = (
        "DONE shots that run at the power limit (time_at_limit_ms > 0), the three slowest to reach 99 % of the rise"
        " per config: temperature with the aim dotted and the site's physical bound dash-dotted (top), power"
        " with P_lim (bottom)" + (f"; the first {xmax:.0f} ms of each shot" if xmax else "")
    )
    return path, cap, counts


# --------------------------------------------------------------------------------------------------
# the distributions over the shots


def _t99_points(done: list[CampaignShot]) -> list[tuple[float, float]]:
    """(bound, t99) of the DONE shots where both are finite and positive."""
    return [
        (s.figures.bound_ms, s.figures.t99_ms)
        for s in done
        if math.isfinite(s.figures.bound_ms)
        and math.isfinite(s.figures.t99_ms)
        and s.figures.bound_ms > 0
        and s.figures.t99_ms > 0
    ]


def _t99_excluded(label: str, done: list[CampaignShot]) -> str:
    """What of a config's DONE shots the t99 figure cannot show ("": nothing)."""
    n_inf = sum(1 for s in done if not math.isfinite(s.figures.bound_ms))
    n_never = sum(1 for s in done if math.isnan(s.figures.t99_ms))
    if n_inf or n_never:
        return f"{label}: {n_inf} with no finite bound (P_lim cannot reach 99 %), {n_never} never at 99 %"
    return ""


def _label_t99_axes(ax_s, ax_e, lo: float, hi: float) -> None:
    x = np.array([lo * 0.8, hi * 1.25])
    ax_s.plot(x, x, "-", color="k", lw=1, label="t99 = bound")
    ax_s.set_xscale("log")
    ax_s.set_yscale("log")
    ax_s.set_xlabel("physical bound: P_lim from loop start, 99 % of the rise (ms)")
    ax_s.set_ylabel("t99 of the shot, measured temperature (ms)")
    ax_s.legend(fontsize=8)
    ax_e.axvline(1.0, color="k", lw=1)
    ax_e.set_xscale("log")
    ax_e.set_xlabel("t99 / bound")
    ax_e.set_ylabel("fraction of DONE shots")
    ax_e.legend(fontsize=8)


def fig_t99(camp: Campaign, out: Path, colors: dict) -> tuple[Path | None, str]:
    fig = _figure(figsize=(11, 4.4))
    ax_s, ax_e = fig.subplots(1, 2)
    excluded, any_pts = [], False
    lo, hi = math.inf, 0.0
    for label in camp.configs():
        done = done_shots(camp.of(label))
        pts = _t99_points(done)
        if text := _t99_excluded(label, done):
            excluded.append(text)
        if not pts:
            continue
        any_pts = True
        b, t = np.array(pts).T
        lo, hi = min(lo, b.min(), t.min()), max(hi, b.max(), t.max())
        ax_s.plot(b, t, ".", ms=4, alpha=0.7, color=colors[label], label=f"{label} ({len(pts)})")
        r = np.sort(t / b)
        ax_e.step(
            r,
            np.arange(1, r.size + 1) / r.size,
            where="post",
            color=colors[label],
            label=f"{label}: median {np.median(r):.2f}, max {r.max():.2f}",
        )
    if not any_pts:
        return None, ""
    _label_t99_axes(ax_s, ax_e, lo, hi)
    path = _save(fig, out / "fig_t99_bound.png")
    cap = (
        "Time to 99 % of the rise against the site's physical bound, per config, DONE shots: scatter with"
        " t99 = bound (left; no controller under P_lim is below it, up to the measurement noise) and the"
        " distribution of t99 / bound (right)"
    )
    if excluded:
        cap += "; not shown: " + "; ".join(excluded)
    return path, cap


def _box_axes(ax, camp: Campaign, key: str, name: str, paper_ms: stats.MeanStd, colors: dict) -> bool:
    """Boxes of one figure per config beside the paper's mean +- std; whether a box was drawn."""
    ax.errorbar([1], [paper_ms.mean], yerr=[paper_ms.std], fmt="s", color="k", capsize=6)
    ticks = ["paper\n(mean ± std)"]
    pos = 2
    drew = False
    for label in camp.configs():
        v = [getattr(s.figures, key) for s in done_shots(camp.of(label))]
        v = [x for x in v if math.isfinite(x)]
        if not v:
            continue
        drew = True
        bp = ax.boxplot([v], positions=[pos], widths=0.5, patch_artist=True)
        for patch in bp["boxes"]:
            patch.set_facecolor(colors[label])
            patch.set_alpha(0.5)
        ticks.append(label)
        pos += 1
    ax.set_xticks(range(1, pos), ticks, fontsize=8)
    ax.set_xlim(0.4, pos - 0.4)
    ax.set_ylabel(name)
    ax.grid(axis="y", alpha=0.3)
    return drew


def fig_box(camp: Campaign, out: Path, colors: dict) -> tuple[Path | None, str]:
    ptab = stats.paper_table2()
    fig = _figure(figsize=(10, 4.2))
    axes = fig.subplots(1, 2)
    drew = False
    for ax, key, name in zip(axes, ("overshoot_pct", "t_rise_ms"), ("M (%)", "t_rise (ms)")):
        drew |= _box_axes(ax, camp, key, name, ptab[key], colors)
    if not drew:
        return None, ""
    path = _save(fig, out / "fig_box.png")
    return path, (
        "M and t_rise per config (DONE shots, measured temperature; box: quartiles, whiskers 1.5 IQR)"
        " beside the paper's Table 2 mean +- std"
    )


# --------------------------------------------------------------------------------------------------
# the sites and the identified population


def fig_sites(camp: Campaign, out: Path, ident: Identification | None) -> tuple[Path | None, str]:
    from retherm.synthesis import UncertaintySet

    sites = treated_sites(camp)
    if not sites:
        return None, ""
    fig = _figure(figsize=(6.2, 4.4))
    ax = fig.subplots()
    px, py = UncertaintySet.paper().polygon()
    ax.fill(px, py, color="k", alpha=0.08, label="paper's band (Table 1, Eq. 4)")
    ok = ident.unflagged() if ident is not None else []
    if ok:
        ax.plot(
            [m.tau_ms for m in ok],
            [m.kappa for m in ok],
            ".",
            ms=2.5,
            color="tab:gray",
            alpha=0.5,
            label=f"identified ({len(ok)})",
        )
    ax.plot(
        [s.tau_ms for s in sites.values()],
        [s.kappa_c_per_mw for s in sites.values()],
        "o",
        ms=4,
        color="tab:blue",
        label=f"treated sites ({len(sites)})",
    )
    fig8_tau, fig8_kappa = [f[0] for f in paper.FIG8_SITES], [f[1] for f in paper.FIG8_SITES]
    ax.plot(fig8_tau, fig8_kappa, "*", ms=11, color="tab:red", label="paper's Fig. 8 sites")
    picks = _nearest_picks(camp)
    ax.plot(
        [sites[p[0]].tau_ms for p in picks],
        [sites[p[0]].kappa_c_per_mw for p in picks],
        "o",
        ms=9,
        mfc="none",
        color="tab:red",
        label="shown in the shot figure",
    )
    ax.set_xlabel("τ (ms)")
    ax.set_ylabel("κ (°C/mW)")
    ax.legend(fontsize=8)
    path = _save(fig, out / "fig_sites.png")
    return path, "The treated sites in the (tau, kappa) plane over the paper's band"


def _fig_population(ok: list, camp: Campaign, out: Path) -> Path:
    """Histograms of the unflagged models' tau and kappa beside the paper's Table 1, the treated sites below."""
    from retherm.sysid.population import PAPER_TABLE1

    sites = treated_sites(camp)
    fig = _figure(figsize=(10, 3.8))
    axes = fig.subplots(1, 2)
    for ax, vals, treated, key, name in (
        (axes[0], [m.tau_ms for m in ok], [s.tau_ms for s in sites.values()], "tau_ms", "τ (ms)"),
        (axes[1], [m.kappa for m in ok], [s.kappa_c_per_mw for s in sites.values()], "kappa", "κ (°C/mW)"),
    ):
        ax.hist(vals, bins=30, color="tab:blue", alpha=0.7, label=f"identified ({len(vals)})")
        p = PAPER_TABLE1[key]
        ax.axvspan(p[0], p[1], color="k", alpha=0.08, label="paper's Table 1 range")
        ax.axvline(p[2], color="k", ls="--", lw=1, label="paper's mean")
        if treated:
            ax.plot(treated, np.zeros(len(treated)), "|", ms=14, color="tab:red", label="treated sites")
        ax.set_xlabel(name)
        ax.set_ylabel("models")
        ax.legend(fontsize=7)
    return _save(fig, out / "fig_population.png")


def fig_identification(ident: Identification, camp: Campaign, out: Path) -> list[tuple[Path, str]]:
    from retherm.sysid.plots import plot_correlation

    figs = []
    ok = ident.unflagged()
    if ok:
        figs.append(
            (
                _fig_population(ok, camp, out),
                "The identified population (unflagged models): tau and kappa beside the paper's Table 1"
                " range, with the treated sites",
            )
        )
    figs.append(
        (
            plot_correlation(ident.models, ident.correlation, out / "fig_correlation.png"),
            "Like the paper's Fig. 5: kappa against tau of the identified models, the fitted line with its band"
            " and the paper's Eq. 4 (`retherm.sysid.plots.plot_correlation`)",
        )
    )
    return figs


# --------------------------------------------------------------------------------------------------
# the section


def figures_section(
    doc: Doc, camp: Campaign, figdir: Path, limits: dict[str, float], ident: Identification | None
) -> list[Path]:
    """Section 5: write the figures to figdir and add them to doc; the paths written."""
    doc.h(2, "5. Figures")
    figdir.mkdir(exist_ok=True)
    colors = config_colors(camp.configs())
    made: list[Path] = []

    def add(path, cap):
        if path is not None:
            made.append(path)
            doc.fig(path, cap)

    add(*fig_representative(camp, figdir, limits, colors))
    p, cap, counts = fig_power_limit(camp, figdir, limits)
    add(p, cap)
    none_at = [lab for lab, n in counts.items() if n == 0 and camp.of(lab)]
    if none_at:
        doc.p(f"No DONE shot of {', '.join(none_at)} ran at the power limit.")
    add(*fig_sites(camp, figdir, ident))
    if ident is not None:
        for p, cap in fig_identification(ident, camp, figdir):
            add(p, cap)
    add(*fig_t99(camp, figdir, colors))
    add(*fig_box(camp, figdir, colors))
    return made


def remove_stale_figures(figdir: Path, made: list[Path]) -> None:
    """Remove the report's figures in figdir that this build did not make (of an earlier build)."""
    for name in FIGURE_FILES:
        f = figdir / name
        if f.exists() and f not in made:
            f.unlink()
