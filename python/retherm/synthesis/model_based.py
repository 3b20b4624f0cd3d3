"""``python tools/synth.py --objective model_based``: the model-based controller's config.

The model-based controller (``cpp/include/retherm/control/model_based.h``)
needs no optimisation: its candidate set is the identified (tau, kappa) band
itself (``summary`` and ``correlation`` of ``models.json``, read by
:class:`~retherm.synthesis.uncertainty.UncertaintySet`, or the paper's
Table 1 and Eq. 4), widened by a margin, with the probe's noise level and
the safety margins. The PID of the base config (the paper's by default) is
its fallback. The config is rendered by the engine's own emitter, parsed
back by its loader, and checked to round-trip the band before it is written;
its figures over the band (noise-free, through the engine code) go into the
provenance.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .configio import write_atomically
from .errors import SynthesisError
from .uncertainty import UncertaintySet

__all__ = ["ModelBasedDesign", "model_based_config", "band_figures", "write_model_based_config"]


@dataclass(frozen=True)
class ModelBasedDesign:
    """The tunables of the model-based controller that are not the band.

    Attributes
    ----------
    noise_c : float
        OA noise, degC standard deviation per sample.
    noise_max_c : float
        Highest noise level still explained before falling back, degC.
    margin_rel : float
        The candidate set is the band widened by this fraction.
    n_tau : int
        Candidate time constants (log-spaced).
    plausibility : float
        Chi-square distance to the best candidate within which a candidate is plausible. 8 (it was 6):
        with a noise seed of its own per shot, 6 let 72 of 24350 simulated shots go over 3 % of the rise +
        0.3 degC (one early 3-4 sigma sample drops the true site out of the set); 8, 13
        (docs/model_based.md).
    calibration_samples : int
        OA samples the site is calibrated on, laser off ([calibration] samples; the base config's 9, 3 ms,
        put the true temperature 0.25-0.41 degC off at 30-50 degC, as much as the whole overshoot
        limit at 30 degC). 36 (12 ms) halves that; over LCM, where the calibration is always noisy, it
        took the shots over the limit from 6.4 % to 0.4 % in simulation (docs/model_based.md).
    """

    noise_c: float = 0.5
    noise_max_c: float = 1.5
    margin_rel: float = 0.25
    n_tau: int = 64
    plausibility: float = 8.0
    prior_weight: float = 12.0
    overshoot_margin_rel: float = 0.02
    overshoot_margin_c: float = 0.2
    memory_ms: float = 30.0
    target_bias_rel: float = 0.01
    target_bias_c: float = 0.1
    trim_time_ms: float = 8.0
    offset_max_rel: float = 0.4
    calibration_samples: int = 36


def model_based_config(uset: UncertaintySet, base, design: ModelBasedDesign = ModelBasedDesign()):
    """The engine config: `base` with ``[controller] type = "model_based"`` over `uset`.

    Parameters
    ----------
    uset : UncertaintySet
        The band (from ``models.json`` or the paper).
    base : _core.EngineConfig
        Source of every other section; its ``[pid]`` is the fallback.
    design : ModelBasedDesign
        Noise level and margins.

    Returns
    -------
    _core.EngineConfig
        Validated (raises ValueError naming the field otherwise).
    """
    import retherm._core as core

    cfg = core.ParseEngineConfig(core.ToToml(base), "base")
    cfg.controller_type = core.ControllerType.kModelBased
    mb = cfg.model_based
    mb.tau_min_ms, mb.tau_max_ms = uset.tau_min_ms, uset.tau_max_ms
    mb.kappa_min_c_per_mw, mb.kappa_max_c_per_mw = uset.kappa_min, uset.kappa_max
    for key, value in uset.config_correlation().items():  # Eq. 4's figures under the config's keys
        setattr(mb, key, value)
    for name in (
        "noise_c",
        "noise_max_c",
        "margin_rel",
        "n_tau",
        "plausibility",
        "prior_weight",
        "overshoot_margin_rel",
        "overshoot_margin_c",
        "memory_ms",
        "target_bias_rel",
        "target_bias_c",
        "trim_time_ms",
        "offset_max_rel",
    ):
        setattr(mb, name, getattr(design, name))
    cfg.model_based = mb
    cal = cfg.calibration
    cal.samples = design.calibration_samples
    cfg.calibration = cal
    cfg.Validate()
    return cfg


def band_figures(
    cfg,
    uset: UncertaintySet,
    aims=(30.0, 35.0, 40.0, 45.0, 50.0),
    n_tau: int = 41,
    n_kappa: int = 7,
    duration_ms: float = 200.0,
) -> dict:
    """Worst figures over a grid of the band, noise-free, through the engine code.

    Returns
    -------
    dict
        ``worst_t99_ms`` (true rise to 99 % of the aim rise), ``worst_peak_over_c``,
        ``t_ratio_after_t99_pct`` (min, max), ``fallbacks``, ``faults``, ``shots``.
    """
    import retherm._core as core

    tau, kappa = uset.grid(n_tau, n_kappa)
    tt = np.repeat(tau, len(aims))
    kk = np.repeat(kappa, len(aims))
    aa = np.tile(np.asarray(aims, float), len(tau))
    rows = core.SimulateShotBatch(cfg, tt, kk, aa, [1] * len(tt), 0.0, duration_ms)
    col = list(core.SHOT_BATCH_COLUMNS).index
    ratio = rows[:, col("ratio_after_t99_pct")]
    return {
        "worst_t99_ms": float(np.max(rows[:, col("t99_ms")])),
        "worst_peak_over_c": float(np.max(rows[:, col("peak_over_c")])),
        "t_ratio_after_t99_pct": [float(np.nanmin(ratio)), float(np.nanmax(ratio))],
        "fallbacks": int(np.sum(rows[:, col("controller_used")] == 2)),
        "faults": int(np.sum(rows[:, col("fault")] != 0)),
        "shots": int(len(tt)),
    }


def write_model_based_config(path, cfg, provenance: dict, header: str = "") -> str:
    """Render `cfg` with `provenance`, check it through the engine's loader, write atomically.

    Raises
    ------
    SynthesisError
        If the engine's loader rejects the text or does not round-trip the band.
    """
    import retherm._core as core

    from .configio import _toml_value

    path = Path(path)
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    text = ("\n".join(lines) + "\n\n" if lines else "") + core.ToToml(cfg).rstrip() + "\n"
    text += "\n[provenance]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in provenance.items())
    try:
        back = core.ParseEngineConfig(text, str(path))
    except ValueError as exc:
        raise SynthesisError(f"the engine rejects the config it would write: {exc}") from exc
    a, b = back.model_based, cfg.model_based
    for name in (
        "tau_min_ms",
        "tau_max_ms",
        "kappa_min_c_per_mw",
        "kappa_max_c_per_mw",
        "slope_c_per_mw_s",
        "intercept_c_per_mw",
        "band_c_per_mw",
        "noise_c",
    ):
        if getattr(a, name) != getattr(b, name):
            raise SynthesisError(f"config does not round-trip model_based.{name}")
    write_atomically(path, text)
    return text
