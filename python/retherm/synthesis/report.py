"""Evaluating a design the same way for every controller, and the side-by-side table."""

from __future__ import annotations

import math

from .family import LoopFamily
from .hinfnorm import hinfnorm_slicot
from .pid import Pid
from .robust import worst_case
from .uncertainty import UncertaintySet
from .verify import engine_config, margins, robust_stability, time_domain
from .weights import PAPER_WEIGHTS, Weights

__all__ = ["evaluate_design", "format_table"]


def evaluate_design(
    label: str,
    pid: Pid,
    prefilter,
    uset: UncertaintySet,
    weights: Weights = PAPER_WEIGHTS,
    base=None,
    disturbance: str = "output",
    shot_grid=(41, 7),
    margin_grid=(25, 5),
    progress=None,
    channels: str = "d",
) -> dict:
    """Every figure of one controller: H-infinity, stability, margins, shots.

    Parameters
    ----------
    label : str
    pid : Pid
    prefilter : (num, den)
    uset : UncertaintySet
    weights : Weights
    base : EngineConfig, optional
    shot_grid, margin_grid : (n_tau, n_kappa)
    channels : {"d", "rd"}
        The performance channel of the index ``gamma`` (and of its ab13dd
        check): the one the design was tuned on. Both channels are reported
        as ``gamma_d`` and ``gamma_rd``.

    Returns
    -------
    dict
        ``gamma`` (worst case over the continuous band, batched search) and
        ``gamma_ab13dd`` (SLICOT at that plant), ``gamma_rd`` (the whole
        ``[r, d]`` channel), the worst plant, robust stability, margins and
        the time-domain worst cases.
    """

    def step(msg):
        if progress is not None:
            progress.set_postfix_str(f"{label}: {msg}")
            progress.update()

    out = {
        "label": label,
        "pid": {
            "kp_mw_per_c": pid.kp_mw_per_c,
            "ti_s": pid.ti_s,
            "td_s": pid.td_s,
            "integrator": pid.integrator,
            "derivative": pid.derivative,
        },
        "prefilter": {"num": list(map(float, prefilter[0])), "den": list(map(float, prefilter[1]))},
    }
    step("worst-case gamma")
    out["channels"] = channels
    by_channel = {ch: worst_case(pid, uset, weights, ch, disturbance) for ch in ("d", "rd")}
    wc = by_channel[channels]
    out["gamma"] = wc.gamma
    out["worst_plant"] = {"tau_ms": wc.tau_ms, "kappa": wc.kappa, "w_rad_s": wc.w_rad_per_sample / pid.ts_s}
    if math.isfinite(wc.gamma):
        fam = LoopFamily([wc.tau_ms], [wc.kappa], weights, channels, disturbance)
        g_ref, w_ref = hinfnorm_slicot(fam.state_space(0, pid))
        out["gamma_ab13dd"] = g_ref
        out["gamma_ab13dd_w_rad_s"] = w_ref / pid.ts_s
        out["gamma_rel_diff"] = abs(g_ref - wc.gamma) / g_ref
    out["gamma_d"] = by_channel["d"].gamma
    out["gamma_rd"] = by_channel["rd"].gamma
    out["worst_plant_rd"] = {"tau_ms": by_channel["rd"].tau_ms, "kappa": by_channel["rd"].kappa}
    step("robust stability")
    rs = robust_stability(pid, uset)
    out["robustly_stable"] = rs.stable
    out["kappa_gain_margin"] = rs.gain_margin_up
    out["kappa_gain_margin_tau_ms"] = rs.tau_at_up_ms
    step("margins")
    mg = margins(pid, uset, *margin_grid)
    out["margins"] = mg.to_dict()
    step("closed-loop shots")
    cfg = engine_config(pid, prefilter, base)
    out["time"] = time_domain(cfg, uset, *shot_grid).to_dict()
    return out


def _f(v, fmt):
    try:
        return format(v, fmt) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    except (TypeError, ValueError):
        return str(v)


def format_table(results) -> str:
    """Side-by-side table of :func:`evaluate_design` results."""
    rows = [
        ("Kp (mW/degC)", lambda r: _f(r["pid"]["kp_mw_per_c"], ".4f")),
        ("Ti (ms)", lambda r: _f(r["pid"]["ti_s"] * 1e3, ".4f")),
        ("Td (ms)", lambda r: _f(r["pid"]["td_s"] * 1e3, ".4f")),
        ("gamma (tuned channel)", lambda r: _f(r["gamma"], ".4f")),
        ("gamma d channel ||[WK KS; WS S]||", lambda r: _f(r["gamma_d"], ".4f")),
        ("  ab13dd at worst plant", lambda r: _f(r.get("gamma_ab13dd", math.inf), ".6f")),
        ("  worst plant tau/kappa", lambda r: f"{r['worst_plant']['tau_ms']:.2f}/{r['worst_plant']['kappa']:.3f}"),
        ("  peak freq (rad/s)", lambda r: _f(r["worst_plant"]["w_rad_s"], ".0f")),
        ("gamma [r,d] channel", lambda r: _f(r["gamma_rd"], ".4f")),
        ("robustly stable", lambda r: "yes" if r["robustly_stable"] else "NO"),
        ("kappa gain margin (exact)", lambda r: _f(r["kappa_gain_margin"], ".3f")),
        ("phase margin (deg)", lambda r: _f(r["margins"]["phase_margin_deg"], ".2f")),
        ("delay margin (ms)", lambda r: _f(r["margins"]["delay_margin_ms"], ".3f")),
        ("Ms = max ||S||", lambda r: _f(r["margins"]["ms"], ".3f")),
        ("max ||KS|| (mW/degC)", lambda r: _f(r["margins"]["mks"], ".3f")),
        ("worst rise, true (ms)", lambda r: _f(r["time"]["true_worst_rise_ms"], ".2f")),
        ("  at tau/kappa/aim", lambda r: "{:.2f}/{:.3f}/{:.0f}".format(*r["time"]["true_at_rise"])),
        ("worst time to 95 %, true (ms)", lambda r: _f(r["time"]["true_worst_t95_ms"], ".1f")),
        ("  at tau/kappa/aim", lambda r: "{:.2f}/{:.3f}/{:.0f}".format(*r["time"]["true_at_t95"])),
        ("worst rise, measured (ms)", lambda r: _f(r["time"]["worst_rise_ms"], ".2f")),
        ("worst M, true (%)", lambda r: _f(r["time"]["true_worst_overshoot_pct"], ".2f")),
        ("  at tau/kappa/aim", lambda r: "{:.2f}/{:.3f}/{:.0f}".format(*r["time"]["true_at_overshoot"])),
        ("worst M, measured (%)", lambda r: _f(r["time"]["worst_overshoot_pct"], ".2f")),
        ("T_ratio true (%)", lambda r: "{:.2f}..{:.2f}".format(*r["time"]["true_t_ratio_pct"])),
        ("T_ratio measured (%)", lambda r: "{:.2f}..{:.2f}".format(*r["time"]["t_ratio_pct"])),
        ("peak power (mW)", lambda r: _f(r["time"]["peak_power_mw"], ".1f")),
        ("faults / shots", lambda r: f"{r['time']['faults']}/{r['time']['n_shots']}"),
    ]
    w0 = max(len(n) for n, _ in rows) + 2
    cols = [[fn(r) for _, fn in rows] for r in results]
    widths = [max(len(r["label"]), *(len(c) for c in col)) + 2 for r, col in zip(results, cols)]
    lines = [" " * w0 + "".join(r["label"].rjust(w) for r, w in zip(results, widths))]
    for i, (name, _) in enumerate(rows):
        lines.append(name.ljust(w0) + "".join(col[i].rjust(w) for col, w in zip(cols, widths)))
    return "\n".join(lines)
