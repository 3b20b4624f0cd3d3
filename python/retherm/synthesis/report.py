"""Evaluating a design the same way for every controller, and the side-by-side table."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from .family import LoopFamily
from .hinfnorm import hinfnorm_slicot
from .pid import Pid
from .robust import worst_case
from .uncertainty import UncertaintySet
from .verify import Margins, TimeDomain, engine_config, margins, robust_stability, time_domain
from .weights import PAPER_WEIGHTS, Weights

__all__ = ["DesignEvaluation", "WorstPlant", "evaluate_design", "format_table"]


@dataclass
class WorstPlant:
    """Where a worst case is: the site (tau ms, kappa degC/mW) and, for the tuned
    channel, the frequency of the peak (rad/s)."""

    tau_ms: float
    kappa: float
    w_rad_s: float | None = None

    def to_dict(self) -> dict:
        out = {"tau_ms": self.tau_ms, "kappa": self.kappa}
        if self.w_rad_s is not None:
            out["w_rad_s"] = self.w_rad_s
        return out


@dataclass
class DeadTimeFigures:
    """A design's robustness with the loop's dead time in the plant (a fractional delay).

    Attributes
    ----------
    dead_time_us : float
        From a step's newest OA sample to the laser applying its command, us
        (the engine measures it: ``dead_time`` of its status and shot results).
    gamma : float
        Worst case over the band on the tuned channel, at ``worst_plant``.
    robustly_stable, kappa_gain_margin
        Exact robust stability over the band and the upward kappa margin.
    phase_margin_deg, delay_margin_ms, ms : float
        The worst classical margins over the margin grid; the delay margin is
        what is left beyond the dead time.
    """

    dead_time_us: float
    gamma: float
    worst_plant: WorstPlant
    robustly_stable: bool
    kappa_gain_margin: float
    phase_margin_deg: float
    delay_margin_ms: float
    ms: float

    def to_dict(self) -> dict:
        d = asdict(self)
        d["worst_plant"] = self.worst_plant.to_dict()
        return d


@dataclass
class DesignEvaluation:
    """Every figure of one controller (:func:`evaluate_design`).

    Attributes
    ----------
    gamma : float
        Worst case over the continuous band (batched search) on the tuned
        channel, at ``worst_plant``; ``gamma_ab13dd`` the same by SLICOT at
        that plant (``inf`` when ``gamma`` is not finite).
    gamma_d, gamma_rd : float
        Both channels' worst cases (``worst_plant_rd``: where ``gamma_rd`` is).
    robustly_stable, kappa_gain_margin, kappa_gain_margin_tau_ms
        Exact robust stability over the band and the upward kappa margin.
    margins : Margins
    time : TimeDomain
        Classical margins and the closed-loop shots' worst cases.
    """

    label: str
    pid: Pid
    prefilter: tuple[list[float], list[float]]
    channels: str
    gamma: float
    worst_plant: WorstPlant
    gamma_d: float
    gamma_rd: float
    worst_plant_rd: WorstPlant
    robustly_stable: bool
    kappa_gain_margin: float
    kappa_gain_margin_tau_ms: float
    margins: Margins
    time: TimeDomain
    gamma_ab13dd: float = math.inf
    gamma_ab13dd_w_rad_s: float | None = None
    gamma_rel_diff: float | None = None
    dead_time: list[DeadTimeFigures] = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (the ``results`` of ``synth --json``)."""
        out = {
            "label": self.label,
            "pid": {
                "kp_mw_per_c": self.pid.kp_mw_per_c,
                "ti_s": self.pid.ti_s,
                "td_s": self.pid.td_s,
                "integrator": self.pid.integrator,
                "derivative": self.pid.derivative,
            },
            "prefilter": {"num": list(self.prefilter[0]), "den": list(self.prefilter[1])},
            "channels": self.channels,
            "gamma": self.gamma,
            "worst_plant": self.worst_plant.to_dict(),
        }
        if self.gamma_rel_diff is not None:  # gamma finite: the SLICOT check was made
            out["gamma_ab13dd"] = self.gamma_ab13dd
            out["gamma_ab13dd_w_rad_s"] = self.gamma_ab13dd_w_rad_s
            out["gamma_rel_diff"] = self.gamma_rel_diff
        out.update(
            {
                "gamma_d": self.gamma_d,
                "gamma_rd": self.gamma_rd,
                "worst_plant_rd": self.worst_plant_rd.to_dict(),
                "robustly_stable": self.robustly_stable,
                "kappa_gain_margin": self.kappa_gain_margin,
                "kappa_gain_margin_tau_ms": self.kappa_gain_margin_tau_ms,
                "margins": self.margins.to_dict(),
                "time": self.time.to_dict(),
                "dead_time": [d.to_dict() for d in self.dead_time],
            }
        )
        return out


def _stepper(progress, label: str):
    """A function announcing each stage of :func:`evaluate_design` on `progress` (if any)."""

    def step(msg):
        if progress is not None:
            progress.set_postfix_str(f"{label}: {msg}")
            progress.update()

    return step


def _ab13dd_check(wc, pid: Pid, weights: Weights, channels: str, disturbance: str) -> dict:
    """SLICOT's norm at the worst plant and its relative difference to the batched one (empty when the
    worst case is not finite): the fields ``gamma_ab13dd*`` of :class:`DesignEvaluation`."""
    if not math.isfinite(wc.gamma):
        return {}
    fam = LoopFamily([wc.tau_ms], [wc.kappa], weights, channels, disturbance)
    g_ref, w_ref = hinfnorm_slicot(fam.state_space(0, pid))
    return {
        "gamma_ab13dd": g_ref,
        "gamma_ab13dd_w_rad_s": w_ref / pid.ts_s,
        "gamma_rel_diff": abs(g_ref - wc.gamma) / g_ref,
    }


def _dead_time_figures(pid, uset, weights, channels, disturbance, margin_grid, dead_times_us, step):
    """The worst case, robust stability and margins again at each dead time."""
    dead = []
    for d_us in dead_times_us:
        step(f"dead time {d_us:g} us")
        wd = worst_case(pid, uset, weights, channels, disturbance, dead_time_us=d_us)
        rsd = robust_stability(pid, uset, dead_time_us=d_us)
        mgd = margins(pid, uset, *margin_grid, dead_time_us=d_us)
        dead.append(
            DeadTimeFigures(
                float(d_us),
                wd.gamma,
                WorstPlant(wd.tau_ms, wd.kappa, wd.w_rad_per_sample / pid.ts_s),
                rsd.stable,
                rsd.gain_margin_up,
                mgd.phase_margin_deg,
                mgd.delay_margin_ms,
                mgd.ms,
            )
        )
    return dead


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
    dead_times_us=(150.0, 400.0),
) -> DesignEvaluation:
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
        The performance channel of the index ``gamma`` (and of its ab13dd check): the one the design was
        tuned on. Both channels are reported as ``gamma_d`` and ``gamma_rd``.
    dead_times_us : sequence of float
        Loop dead times (us) at which gamma, robust stability and the margins are evaluated again
        (:class:`DeadTimeFigures`): what a bridge costs.

    Returns
    -------
    DesignEvaluation
    """
    step = _stepper(progress, label)
    step("worst-case gamma")
    by_channel = {ch: worst_case(pid, uset, weights, ch, disturbance) for ch in ("d", "rd")}
    wc = by_channel[channels]
    ab13dd = _ab13dd_check(wc, pid, weights, channels, disturbance)
    step("robust stability")
    rs = robust_stability(pid, uset)
    step("margins")
    mg = margins(pid, uset, *margin_grid)
    dead = _dead_time_figures(pid, uset, weights, channels, disturbance, margin_grid, dead_times_us, step)
    step("closed-loop shots")
    cfg = engine_config(pid, prefilter, base)
    return DesignEvaluation(
        label=label,
        pid=pid,
        prefilter=(list(map(float, prefilter[0])), list(map(float, prefilter[1]))),
        channels=channels,
        gamma=wc.gamma,
        worst_plant=WorstPlant(wc.tau_ms, wc.kappa, wc.w_rad_per_sample / pid.ts_s),
        gamma_d=by_channel["d"].gamma,
        gamma_rd=by_channel["rd"].gamma,
        worst_plant_rd=WorstPlant(by_channel["rd"].tau_ms, by_channel["rd"].kappa),
        robustly_stable=rs.stable,
        kappa_gain_margin=rs.gain_margin_up,
        kappa_gain_margin_tau_ms=rs.tau_at_up_ms,
        margins=mg,
        time=time_domain(cfg, uset, *shot_grid),
        dead_time=dead,
        **ab13dd,
    )


def _f(v, fmt):
    try:
        return format(v, fmt) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    except (TypeError, ValueError):
        return str(v)


def _dead_time_rows(i: int, dead_time_us: float) -> list:
    """The table's rows of the design's i-th dead time."""

    def fig(r):
        return r.dead_time[i]

    def stable(r):
        return f"{'yes' if fig(r).robustly_stable else 'NO'} / {_f(fig(r).kappa_gain_margin, '.3f')}"

    def phase_delay(r):
        return f"{_f(fig(r).phase_margin_deg, '.2f')} / {_f(fig(r).delay_margin_ms, '.3f')}"

    return [
        (f"with dead time {dead_time_us:g} us: gamma", lambda r: _f(fig(r).gamma, ".4f")),
        ("  robustly stable / kappa GM", stable),
        ("  PM (deg) / delay margin left (ms)", phase_delay),
        ("  Ms", lambda r: _f(fig(r).ms, ".3f")),
    ]


def format_table(results: list[DesignEvaluation]) -> str:
    """Side-by-side table of :func:`evaluate_design` results."""
    rows = [
        ("Kp (mW/degC)", lambda r: _f(r.pid.kp_mw_per_c, ".4f")),
        ("Ti (ms)", lambda r: _f(r.pid.ti_s * 1e3, ".4f")),
        ("Td (ms)", lambda r: _f(r.pid.td_s * 1e3, ".4f")),
        ("gamma (tuned channel)", lambda r: _f(r.gamma, ".4f")),
        ("gamma d channel ||[WK KS; WS S]||", lambda r: _f(r.gamma_d, ".4f")),
        ("  ab13dd at worst plant", lambda r: _f(r.gamma_ab13dd, ".6f")),
        ("  worst plant tau/kappa", lambda r: f"{r.worst_plant.tau_ms:.2f}/{r.worst_plant.kappa:.3f}"),
        ("  peak freq (rad/s)", lambda r: _f(r.worst_plant.w_rad_s, ".0f")),
        ("gamma [r,d] channel", lambda r: _f(r.gamma_rd, ".4f")),
        ("robustly stable", lambda r: "yes" if r.robustly_stable else "NO"),
        ("kappa gain margin (exact)", lambda r: _f(r.kappa_gain_margin, ".3f")),
        ("phase margin (deg)", lambda r: _f(r.margins.phase_margin_deg, ".2f")),
        ("delay margin (ms)", lambda r: _f(r.margins.delay_margin_ms, ".3f")),
        ("Ms = max ||S||", lambda r: _f(r.margins.ms, ".3f")),
        ("max ||KS|| (mW/degC)", lambda r: _f(r.margins.mks, ".3f")),
        ("worst rise, true (ms)", lambda r: _f(r.time.true_worst_rise_ms, ".2f")),
        ("  at tau/kappa/aim", lambda r: "{:.2f}/{:.3f}/{:.0f}".format(*r.time.true_at_rise)),
        ("worst time to 95 %, true (ms)", lambda r: _f(r.time.true_worst_t95_ms, ".1f")),
        ("  at tau/kappa/aim", lambda r: "{:.2f}/{:.3f}/{:.0f}".format(*r.time.true_at_t95)),
        ("worst rise, measured (ms)", lambda r: _f(r.time.worst_rise_ms, ".2f")),
        ("worst M, true (%)", lambda r: _f(r.time.true_worst_overshoot_pct, ".2f")),
        ("  at tau/kappa/aim", lambda r: "{:.2f}/{:.3f}/{:.0f}".format(*r.time.true_at_overshoot)),
        ("worst M, measured (%)", lambda r: _f(r.time.worst_overshoot_pct, ".2f")),
        ("T_ratio true (%)", lambda r: "{:.2f}..{:.2f}".format(*r.time.true_t_ratio_pct)),
        ("T_ratio measured (%)", lambda r: "{:.2f}..{:.2f}".format(*r.time.t_ratio_pct)),
        ("peak power (mW)", lambda r: _f(r.time.peak_power_mw, ".1f")),
        ("faults / shots", lambda r: f"{r.time.faults}/{r.time.n_shots}"),
    ]
    for i, d in enumerate(results[0].dead_time if results else []):
        rows += _dead_time_rows(i, d.dead_time_us)
    w0 = max(len(n) for n, _ in rows) + 2
    cols = [[fn(r) for _, fn in rows] for r in results]
    widths = [max(len(r.label), *(len(c) for c in col)) + 2 for r, col in zip(results, cols)]
    lines = [" " * w0 + "".join(r.label.rjust(w) for r, w in zip(results, widths))]
    for i, (name, _) in enumerate(rows):
        lines.append(name.ljust(w0) + "".join(col[i].rjust(w) for col, w in zip(cols, widths)))
    return "\n".join(lines)
