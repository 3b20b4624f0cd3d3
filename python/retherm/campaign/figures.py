"""The figures of one treated shot, from its 1 kHz trace.

One function for every source of shots (a result heard over LCM, a shot
simulated through the bindings, a shot read back from an lcm-logger file), so
that a campaign over LCM and its simulation are judged by the same code. The
paper's metrics (t_rise, M, T_ratio, M_fit) come from
:func:`retherm.metrics.shot_metrics`; this module adds the time to 99 % of the
rise, the power figures and the site's physical bound.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from retherm.aom_command_t import aom_command_t
from retherm.metrics import shot_metrics

#: the share of the rise that "reached the aim" means for t99 and the bound
T99_FRACTION = 0.99


@dataclass(frozen=True)
class ShotFigures:
    """Figures of one shot; temperatures in absolute degC, NaN where undefined.

    Attributes
    ----------
    t_rise_ms : first time the temperature reaches the aim (the paper's t_rise).
    t99_ms : first time it covers 99 % of the rise (start -> aim), interpolated.
    t_ratio_pct, overshoot_pct, m_fit_pct : the paper's T_ratio, M and M_fit.
    peak_temperature_c : highest temperature from loop start on.
    peak_power_mw, mean_power_mw : highest and mean command while controlling.
    energy_mj : sum of the commands times 1 ms.
    time_at_limit_ms : time commanded at the power limit.
    bound_ms : the site's physical bound: the time 120 mW (the limit) applied
        from loop start takes to bring its true temperature to 99 % of the
        rise; inf when the limit cannot reach it.
    t99_over_bound : t99_ms / bound_ms.
    """

    t_rise_ms: float
    t99_ms: float
    t_ratio_pct: float
    overshoot_pct: float
    m_fit_pct: float
    peak_temperature_c: float
    peak_power_mw: float
    mean_power_mw: float
    energy_mj: float
    time_at_limit_ms: float
    bound_ms: float
    t99_over_bound: float

    def as_dict(self) -> dict:
        return asdict(self)


FIGURE_COLUMNS = tuple(f.name for f in fields(ShotFigures))


def physical_bound_ms(
    tau_ms: float, kappa_c_per_mw: float, rise_c: float, power_max_mw: float, fraction: float = T99_FRACTION
) -> float:
    """Time for `fraction` of `rise_c` on a first-order site heated at `power_max_mw` from t = 0.

    The true rise is kappa P (1 - exp(-t / tau)); no controller under the
    power limit reaches the aim earlier. inf when kappa P <= fraction * rise.
    """
    reach = kappa_c_per_mw * power_max_mw
    if not (tau_ms > 0 and reach > 0 and rise_c > 0):
        raise ValueError(f"bound needs tau_ms > 0, kappa * power > 0 and rise > 0 (got {tau_ms}, {reach}, {rise_c})")
    x = fraction * rise_c / reach
    return math.inf if x >= 1.0 else -tau_ms * math.log1p(-x)


def first_crossing_ms(t_ms, temperature_c, level_c: float) -> float:
    """First time the trace reaches `level_c` (linear interpolation); NaN if never."""
    t = np.asarray(t_ms, dtype=float)
    y = np.asarray(temperature_c, dtype=float)
    above = np.nonzero(y >= level_c)[0]
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0 or not math.isfinite(y[k - 1]):
        return float(t[k])
    return float(t[k - 1] + (level_c - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1]))


def shot_figures(
    t_ms,
    temperature_c,
    power_mw,
    state,
    aim_c: float,
    start_c: float,
    tau_ms: float,
    kappa_c_per_mw: float,
    power_max_mw: float,
) -> ShotFigures:
    """Figures of one shot's trace (the layout of ``shot_result_t``: ms from loop start).

    Parameters
    ----------
    t_ms, temperature_c, power_mw, state : array_like
        The 1 kHz trace: times from loop start (negative while calibrating),
        the temperature (measured, or the true one of a simulation), the
        commanded power and the engine state per step. The figures are of
        the control steps (state CONTROLLING), as the engine's own metrics.
    aim_c, start_c : float
        Aim and start temperature, degC.
    tau_ms, kappa_c_per_mw : float
        The site (for its bound).
    power_max_mw : float
        The config's power limit.
    """
    t = np.asarray(t_ms, dtype=float)
    y = np.asarray(temperature_c, dtype=float)
    p = np.asarray(power_mw, dtype=float)
    s = np.asarray(state)
    if not (t.shape == y.shape == p.shape == s.shape) or t.ndim != 1:
        raise ValueError(f"trace columns must be 1-D of one length: {t.shape}, {y.shape}, {p.shape}, {s.shape}")
    if not aim_c > start_c:
        raise ValueError(f"aim {aim_c} degC must be above the start temperature {start_c} degC")
    loop = (t >= 0) & np.isfinite(y) & (s == aom_command_t.STATE_CONTROLLING)
    m = shot_metrics(t[loop], y[loop], aim_c)  # raises when the loop never started
    t99 = first_crossing_ms(t[loop], y[loop], start_c + T99_FRACTION * (aim_c - start_c))
    ctl = s == aom_command_t.STATE_CONTROLLING
    pc = p[ctl]
    bound = physical_bound_ms(tau_ms, kappa_c_per_mw, aim_c - start_c, power_max_mw)
    return ShotFigures(
        t_rise_ms=m.t_rise_ms,
        t99_ms=t99,
        t_ratio_pct=m.t_ratio_pct,
        overshoot_pct=m.overshoot_pct,
        m_fit_pct=m.m_fit_pct,
        peak_temperature_c=m.peak_temperature_c,
        peak_power_mw=float(pc.max()) if pc.size else 0.0,
        mean_power_mw=float(pc.mean()) if pc.size else 0.0,
        energy_mj=float(pc.sum() * 1e-3),
        time_at_limit_ms=float(np.count_nonzero(pc >= power_max_mw * (1 - 1e-9))),
        bound_ms=bound,
        t99_over_bound=t99 / bound if math.isfinite(bound) else math.nan,
    )


def no_figures() -> ShotFigures:
    """All NaN: a shot that faulted before its loop started."""
    return ShotFigures(*([math.nan] * len(FIGURE_COLUMNS)))


def trace_figures(
    trace: dict,
    aim_c: float,
    start_c: float,
    tau_ms: float,
    kappa_c_per_mw: float,
    power_max_mw: float,
    temperature_c=None,
) -> ShotFigures:
    """:func:`shot_figures` of a trace dict (t_ms, temperature_c, power_mw, state), or of another
    temperature on its steps (a simulation's true one); all NaN when the trace has no loop (a
    rejected shot, or one that faulted while calibrating)."""
    try:
        temp = trace["temperature_c"] if temperature_c is None else temperature_c
        return shot_figures(
            trace["t_ms"], temp, trace["power_mw"], trace["state"], aim_c, start_c, tau_ms, kappa_c_per_mw, power_max_mw
        )
    except (ValueError, KeyError):
        return no_figures()
