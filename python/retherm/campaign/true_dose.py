"""The true thermal dose of a shot: the Arrhenius integral (docs/dose.md) of the site's true temperature, which
only a simulation knows, by the engine's own constants and tissue rule (the config's [dose], retherm._core).

Two sources of truth, one rule: from the loop's first step to the step that turned the laser off.

- :func:`true_dose_at_laser_off`: a simulated shot (SimulateShot's true temperature at the control instants);
  the engine's own DoseAccumulator over them.
- :func:`true_dose_of_plant_truth`: a shot over LCM, from the plant's 1 kHz truth (retherm-plant
  --publish-truth, plant_truth_t): trapezoids over the reports' own stamps, from the last report before the
  laser came on to the laser-off, taken half-way between the last report with power and the first without
  (it fell somewhere in that millisecond; the first report without power alone put the true dose ~1 % high
  at a 55 degC hold: one more millisecond of it). The rows are of one shot: a controller may command 0 mW for
  a step mid-shot (the model-based one did, at its hold), so the laser-off is after the last report with
  power, not the first without.
"""

from __future__ import annotations

import math

import numpy as np

from retherm import _core

#: EngineState::kControlling, as the trace's state column holds it
_CONTROLLING = 2


def true_dose_at_laser_off(cfg, trace: dict, true_c: np.ndarray, start_c: float) -> float:
    """The thermal dose of the site's true temperature at the control instants, by the engine's own rule
    (_core.DoseAccumulator, the config's [dose]), from the loop's first step to the one that turned the laser
    off (the first after the loop not CONTROLLING); NaN for a shot that never controlled."""
    t, state = trace["t_ms"], trace["state"]
    loop = np.flatnonzero(t >= 0.0)
    if loop.size == 0:
        return math.nan
    ended = loop[state[loop] != _CONTROLLING]
    end = int(ended[0]) if ended.size else int(loop[-1])
    acc = _core.DoseAccumulator()
    acc.Begin(cfg.dose, start_c, cfg.ts_s)
    for k in loop[loop <= end]:
        acc.Add(float(true_c[k]))
    return acc.omega()


def true_dose_of_plant_truth(dose_cfg, start_c: float, rows) -> float:
    """Omega of the plant's true temperature over one shot: `rows` are (utime_us, temperature_c, power_mw) of its
    truth reports in arrival order, covering the shot and nothing after it but the cooling (from before the
    laser came on to after it went off for the last time);
    `dose_cfg` the engine's [dose] (_core.DoseConfig), `start_c` the shot's start temperature (the tissue rule's
    base). NaN when the rows do not hold a whole irradiation (the laser never on, or not off again)."""

    def rate(x: float) -> float:
        return _core.ArrheniusRatePerS(dose_cfg, _core.TissueTemperatureC(dose_cfg, float(x), start_c))

    u = np.asarray([r[0] for r in rows], dtype=float)
    temp = np.asarray([r[1] for r in rows], dtype=float)
    power = np.asarray([r[2] for r in rows], dtype=float)
    on = np.flatnonzero(power > 0.0)
    if on.size == 0:
        return math.nan
    first, last = int(on[0]), int(on[-1])  # the first and the last report with power
    if last + 1 >= power.size:
        return math.nan
    lo = max(first - 1, 0)
    r = np.asarray([rate(x) for x in temp[lo : last + 1]])
    omega = float(np.sum(0.5 * (r[1:] + r[:-1]) * np.diff(u[lo : last + 1])))
    # half-way to the first report without power: the expected laser-off instant, its temperature interpolated
    mid_c = 0.5 * (temp[last] + temp[last + 1])
    omega += 0.5 * (r[-1] + rate(mid_c)) * 0.5 * (u[last + 1] - u[last])
    return omega * 1e-6
