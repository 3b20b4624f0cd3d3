"""Figures of a synthesis run (matplotlib, Agg backend, PNG).

* :func:`plot_sensitivities`: ``|S|`` and ``|K S|`` across the family
  against the inverse weights ``gamma / |W_S|`` and ``gamma / |W_K|``;
* :func:`plot_shots`: closed-loop shots through the engine across the
  family, true and measured temperature and the power;
* :func:`plot_band`: the (tau, kappa) band, the scenario plants and the
  worst-case points;
* :func:`plot_tradeoff`: worst rise against worst M of the time-domain front.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .family import LoopFamily
from .uncertainty import UncertaintySet
from .weights import PAPER_WEIGHTS, Weights

__all__ = ["plot_sensitivities", "plot_shots", "plot_band", "plot_tradeoff"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sensitivities(designs, uset: UncertaintySet, path, weights: Weights = PAPER_WEIGHTS, ts_s: float = 1e-3):
    """``|S|``, ``|KS|`` of each design over the family with ``gamma/|W|``.

    Parameters
    ----------
    designs : sequence of (label, Pid, gamma)
    """
    plt = _plt()
    tau, kap = uset.grid(12, 3)
    w = np.geomspace(1e-3, np.pi, 400)
    z = np.exp(1j * w)
    ws, wk, _ = weights.response(z)
    fig, axes = plt.subplots(2, len(designs), figsize=(4.2 * len(designs), 6.0), squeeze=False, sharex=True)
    for j, (label, pid, gamma) in enumerate(designs):
        fam = LoopFamily(tau, kap, weights)
        s, ks = fam.sensitivity(pid, np.broadcast_to(w, (len(fam), w.size)))
        cmap = plt.get_cmap("viridis")
        for i in range(len(fam)):
            c = cmap((np.log(tau[i]) - np.log(tau.min())) / np.ptp(np.log(tau)))
            axes[0, j].loglog(w / ts_s, np.abs(s[i]), color=c, lw=0.7)
            axes[1, j].loglog(w / ts_s, np.abs(ks[i]), color=c, lw=0.7)
        axes[0, j].loglog(w / ts_s, gamma / np.abs(ws), "r--", lw=1.2, label="gamma/|W_S|")
        axes[1, j].loglog(w / ts_s, gamma / np.abs(wk), "r--", lw=1.2, label="gamma/|W_K|")
        axes[0, j].set_title(f"{label} (gamma = {gamma:.3f})", fontsize=9)
        axes[0, j].set_ylim(1e-3, 1e2)
        axes[1, j].set_ylim(1e-2, 1e3)
        axes[1, j].set_xlabel("rad/s")
        for a in axes[:, j]:
            a.grid(True, which="both", lw=0.3)
            a.legend(fontsize=7, loc="lower right")
    axes[0, 0].set_ylabel("|S|")
    axes[1, 0].set_ylabel("|K S|  (mW/degC)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_shots(designs, uset: UncertaintySet, path, aims_c=(30.0, 40.0, 50.0), duration_ms: float = 120.0):
    """Simulated shots through the engine across the band, per design.

    Parameters
    ----------
    designs : sequence of (label, EngineConfig)
    """
    import retherm._core as core

    plt = _plt()
    tau, kap = uset.grid(4, 3)
    fig, axes = plt.subplots(2, len(designs), figsize=(4.2 * len(designs), 6.0), squeeze=False, sharex=True)
    cmap = plt.get_cmap("plasma")
    for j, (label, cfg) in enumerate(designs):
        for i, (t, k) in enumerate(zip(tau, kap)):
            for aim in aims_c:
                r = core.SimulateShot(
                    cfg,
                    core.ThermalSiteParams(float(t), float(k), 20.0),
                    core.OaProbeParams(),
                    core.ShotRequest(1, aim, duration_ms),
                    core.ShotSimulationOptions(),
                )
                c = cmap(i / max(len(tau) - 1, 1) * 0.9)
                tm = np.asarray(r.t_ms)
                axes[0, j].plot(tm, np.asarray(r.true_temperature_c), color=c, lw=0.7)
                axes[1, j].plot(tm, np.asarray(r.power_mw), color=c, lw=0.7)
        for aim in aims_c:
            axes[0, j].axhline(aim, color="k", lw=0.5, ls=":")
        axes[1, j].axhline(cfg.limits.power_max_mw, color="r", lw=0.8, ls="--")
        axes[0, j].set_title(label, fontsize=9)
        axes[1, j].set_xlabel("ms from loop start")
        for a in axes[:, j]:
            a.grid(True, lw=0.3)
            a.set_xlim(-3, duration_ms)
    axes[0, 0].set_ylabel("true temperature (degC)")
    axes[1, 0].set_ylabel("power (mW)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_band(uset: UncertaintySet, path, scenarios=None, marks=()):
    """The band with scenario plants and marked worst-case points.

    Parameters
    ----------
    scenarios : (tau_ms, kappa), optional
    marks : sequence of (label, tau_ms, kappa, marker[, size])
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    px, py = uset.polygon()
    ax.fill(px, py, color="0.85", label="uncertainty set")
    if scenarios is not None:
        ax.plot(scenarios[0], scenarios[1], "k.", ms=6, label="scenario plants (H-inf)")
    for mk in marks:
        label, t, k, m = mk[:4]
        ax.plot([t], [k], m, ms=mk[4] if len(mk) > 4 else 10, mfc="none", mew=1.6, label=label)
    ax.set_xlabel("tau (ms)")
    ax.set_ylabel("kappa (degC/mW)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def plot_tradeoff(front, path, points=()):
    """Worst rise against worst M.

    Parameters
    ----------
    front : sequence of (rise_ms, m_pct)
    points : sequence of (label, rise_ms, m_pct, marker)
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    if len(front):
        f = np.asarray(front, dtype=float)
        ax.plot(f[:, 0], f[:, 1], "o-", color="C0", ms=4, label="front (time objective)")
    for label, r, m, mk in points:
        ax.plot([r], [m], mk, ms=9, label=label)
    ax.set_xlabel("worst rise time over the band (ms, true temperature)")
    ax.set_ylabel("worst overshoot M (%)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
