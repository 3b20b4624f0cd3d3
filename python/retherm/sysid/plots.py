"""Figures like the paper's Figs. 3, 4 and 5 (PNG files, no display needed).

Uses :class:`matplotlib.figure.Figure` directly (no pyplot state, no GUI
backend), so it works headless and in tests.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from retherm.band import UncertaintySet

from .population import PAPER_CORRELATION

__all__ = ["plot_data", "plot_validation", "plot_correlation", "write_all"]


def plot_data(datasets, path: str | Path) -> Path:
    """Fig. 3: superimposed inputs (top) and outputs (bottom) of all data sets."""
    fig = Figure(figsize=(7, 5), layout="constrained")
    ax_u, ax_y = fig.subplots(2, 1, sharex=True)
    for d in datasets:
        t_ms = np.arange(d.n_samples) * d.ts_s * 1e3
        ax_u.plot(t_ms, d.power_mw, lw=0.5, alpha=0.4, color="tab:green")
        ax_y.plot(t_ms, d.delta_t_c, lw=0.5, alpha=0.4, color="tab:red")
    ax_u.set_ylabel("P_L (mW)")
    ax_y.set_ylabel("ΔT (°C)")
    ax_y.set_xlabel("time (ms)")
    ax_u.set_title(f"{len(datasets)} data sets")
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


def plot_validation(pairs, path: str | Path) -> Path:
    """Fig. 4: measured and simulated output for (dataset, model) pairs."""
    fig = Figure(figsize=(7, 2.6 * len(pairs)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(pairs), 1))
    for ax, (d, m) in zip(axes, pairs):
        t_ms = np.arange(d.n_samples) * d.ts_s * 1e3
        ax.plot(t_ms, d.delta_t_c, "-", color="tab:red", label="measured")
        ax.plot(t_ms, m.simulate(d.power_mw), "--", color="gray", label="simulated")
        ax.set_title(f"{d.name}: {m.structure.upper()}, BFR {m.bfr:.2f} %, tau {m.tau_ms:.1f} ms, kappa {m.kappa:.3f}")
        ax.set_ylabel("ΔT (°C)")
        ax.legend(loc="lower right")
    axes[-1].set_xlabel("time (ms)")
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


def plot_correlation(models, correlation: dict, path: str | Path) -> Path:
    """Fig. 5: kappa against tau, the fitted line with its band, and Eq. 4."""
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    ok = [m for m in models if not m.flags]
    bad = [m for m in models if m.flags and np.isfinite(m.tau_ms) and np.isfinite(m.kappa)]
    ax.plot([m.tau_ms for m in ok], [m.kappa for m in ok], ".", ms=4, label="models")
    lo = min([m.tau_ms for m in ok] or [5.0])
    hi = max([m.tau_ms for m in ok] or [80.0])
    kmax = max([m.kappa for m in ok] or [2.0])
    xlim, ylim = (0.0, 1.3 * hi), (0.0, 1.3 * kmax)
    shown = [m for m in bad if 0 <= m.tau_ms <= xlim[1] and 0 <= m.kappa <= ylim[1]]
    if bad:
        ax.plot(
            [m.tau_ms for m in shown],
            [m.kappa for m in shown],
            "x",
            ms=4,
            color="tab:gray",
            label=f"flagged, excluded ({len(bad)}, {len(bad) - len(shown)} off scale)",
        )
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    t = np.linspace(lo, hi, 50)
    if correlation.get("slope_per_s") is not None:
        a, b, w = correlation["slope_per_s"], correlation["intercept"], correlation["band"]
        k = a * t * 1e-3 + b
        ax.plot(t, k, "-", color="k", label=f"{correlation['method']}: κ = {a:.2f} τ + {b:.2f} ± {w:.2f}")
        ax.fill_between(t, k - w, k + w, color="k", alpha=0.1)
    p = PAPER_CORRELATION
    ax.plot(
        t,
        UncertaintySet.paper().centre_kappa(t),
        ":",
        color="tab:red",
        label=f"paper: κ = {p['slope_per_s']} τ + {p['intercept']} ± {p['band']}",
    )
    ax.set_xlabel("τ (ms)")
    ax.set_ylabel("κ (°C/mW)")
    ax.legend(fontsize=8)
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


def write_all(result, datasets, directory: str | Path) -> list[Path]:
    """Write fig3_data.png, fig4_validation.png and fig5_correlation.png."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    by_name = {d.name: d for d in datasets}
    out = [plot_data(datasets, directory / "fig3_data.png")]
    chosen = [(by_name[s.name], s.model) for s in result.sets if s.model is not None and s.name in by_name]
    if chosen:
        best = max(chosen, key=lambda p: p[1].bfr)
        worst = min(chosen, key=lambda p: p[1].bfr)
        out.append(plot_validation([best, worst], directory / "fig4_validation.png"))
    out.append(plot_correlation(result.chosen_models, result.correlation(), directory / "fig5_correlation.png"))
    return out
