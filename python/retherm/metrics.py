"""The paper's shot metrics (Sec. 4) computed from a trace.

The engine computes t_rise, M and T_ratio online (C++); this module computes
the same from any recorded trace (a CSV, an LCM result, the true temperature
of a simulation) and adds M_fit, the overshoot of a 7th-order polynomial fit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class ShotMetrics:
    """Metrics of one shot, with T in absolute degC.

    Attributes
    ----------
    t_rise_ms : time from loop start until T first reaches the aim (linear
        interpolation between samples); NaN if never.
    overshoot_pct : M = (max T - T_aim) / T_aim * 100.
    t_ratio_pct : mean T after t_rise / T_aim * 100; NaN if never reached.
    m_fit_pct : M of a 7th-order polynomial fit of T over the loop.
    """

    t_rise_ms: float
    overshoot_pct: float
    t_ratio_pct: float
    m_fit_pct: float
    peak_temperature_c: float

    def as_dict(self) -> dict:
        return asdict(self)


def shot_metrics(t_ms, temperature_c, aim_c: float, fit_order: int = 7) -> ShotMetrics:
    """Metrics of a trace from loop start on.

    Parameters
    ----------
    t_ms : array_like
        Sample times in ms from loop start; samples with t < 0 (calibration)
        and non-finite temperatures are ignored.
    temperature_c : array_like
        Temperature in absolute degC at those times.
    aim_c : float
        Aim temperature, degC.
    fit_order : int
        Order of the polynomial of M_fit (the paper: 7).
    """
    t = np.asarray(t_ms, dtype=float)
    y = np.asarray(temperature_c, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f"t_ms and temperature_c must be 1-D of equal length: {t.shape} vs {y.shape}")
    keep = (t >= 0) & np.isfinite(y)
    t, y = t[keep], y[keep]
    if t.size == 0:
        raise ValueError("the trace has no finite samples from loop start on")
    above = np.nonzero(y >= aim_c)[0]
    if above.size == 0:
        t_rise = np.nan
        ratio = np.nan
    else:
        k = above[0]
        if k == 0:
            t_rise = t[0]
        else:
            t_rise = t[k - 1] + (aim_c - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1])
        ratio = float(np.mean(y[k:]) / aim_c * 100.0)
    m = float((np.max(y) - aim_c) / aim_c * 100.0)
    if t.size > fit_order + 1:
        x = (t - t.mean()) / (np.ptp(t) or 1.0)
        fit = np.polynomial.Polynomial.fit(x, y, fit_order)
        m_fit = float((np.max(fit(np.linspace(x.min(), x.max(), 20 * t.size))) - aim_c) / aim_c * 100.0)
    else:
        m_fit = np.nan
    return ShotMetrics(float(t_rise), m, ratio, m_fit, float(np.max(y)))


def fit_overshoot_pct(t_ms, temperature_c, aim_c: float) -> float:
    """M_fit of a shot's trace (:func:`shot_metrics`), NaN when it has none: no
    finite sample from loop start on (a fault while calibrating), or no aim."""
    if not (np.size(t_ms) and aim_c > 0):
        return float("nan")
    try:
        return shot_metrics(t_ms, temperature_c, aim_c).m_fit_pct
    except ValueError:
        return float("nan")
