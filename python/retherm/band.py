"""The band of sites: the (tau, kappa) set of the paper's Table 1 and Eq. 4, or of an identified population.

The band is the tau-kappa correlation (the paper's Eq. 4)

    kappa = slope_per_s * tau_s + intercept +- band,

clipped to ``[kappa_min, kappa_max]``, for tau in ``[tau_min, tau_max]``.
A point of the set is addressed by ``(tau_ms, s)`` with the normalised band
offset ``s`` in [0, 1]: ``kappa = lo(tau) + s (hi(tau) - lo(tau))``.

Eq. 4's line (the kappa of the band's centre at a tau) is computed in one
place, :meth:`UncertaintySet.centre_kappa`; everything that draws sites on it
or plots it calls that.

The same three figures have two sets of keys, both file formats that stay as
they are: ``slope_c_per_mw_s``, ``intercept_c_per_mw``, ``band_c_per_mw`` in
:data:`retherm.paper.CORRELATION` and the engine's ``[model_based]`` config,
and ``slope_per_s``, ``intercept``, ``band`` in a models file
(``tools/identify.py``) and in :class:`UncertaintySet`.  The translation
between them is :func:`correlation_from_config_keys` and
:func:`correlation_to_config_keys` (nowhere else).

This module imports numpy, :mod:`retherm.paper` and :mod:`retherm._core` only
(which ``import retherm`` loads anyway); reading a models file imports
:mod:`retherm.sysid.models_file` when it is asked for.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from retherm import _core, paper

__all__ = [
    "CORRELATION_KEYS",
    "PAPER_CORRELATION",
    "UncertaintySet",
    "UncertaintySetError",
    "correlation_from_config_keys",
    "correlation_to_config_keys",
]


class UncertaintySetError(ValueError):
    """The uncertainty set (or the models file it comes from) is invalid."""


#: Eq. 4's figures: the key of each in retherm.paper and the model-based config -> its key in a models file
#: and in UncertaintySet (the order is the order they are written in)
CORRELATION_KEYS = {"slope_c_per_mw_s": "slope_per_s", "intercept_c_per_mw": "intercept", "band_c_per_mw": "band"}


def correlation_from_config_keys(figures: Mapping) -> dict:
    """Eq. 4's figures under the keys of a models file (``slope_per_s``, ``intercept``, ``band``) from
    those of :data:`retherm.paper.CORRELATION` and the model-based config (``slope_c_per_mw_s``, ...)."""
    return {models_key: figures[config_key] for config_key, models_key in CORRELATION_KEYS.items()}


def correlation_to_config_keys(figures: Mapping) -> dict:
    """The inverse of :func:`correlation_from_config_keys`."""
    return {config_key: figures[models_key] for config_key, models_key in CORRELATION_KEYS.items()}


#: the paper's Eq. 4 (retherm.paper) under the keys of a models file: kappa = 17.33 * tau[s] + 0.36 +- 0.2
PAPER_CORRELATION = correlation_from_config_keys(paper.CORRELATION)


@dataclass(frozen=True)
class UncertaintySet:
    """The (tau, kappa) band the controller must be robust over.

    Attributes
    ----------
    tau_min_ms, tau_max_ms : float
        Range of the time constant, ms.
    kappa_min, kappa_max : float
        Range of the static gain, degC/mW (the band is clipped to it).
    slope_per_s, intercept, band : float
        ``kappa = slope_per_s * tau_s + intercept +- band``.
    source : str
        Where the figures come from (``"paper"`` or the models file path).
    sha256 : str
        SHA-256 of the models file ('' for the paper's figures).
    """

    tau_min_ms: float
    tau_max_ms: float
    kappa_min: float
    kappa_max: float
    slope_per_s: float
    intercept: float
    band: float
    source: str = "paper"
    sha256: str = ""

    def __post_init__(self):
        vals = (
            self.tau_min_ms,
            self.tau_max_ms,
            self.kappa_min,
            self.kappa_max,
            self.slope_per_s,
            self.intercept,
            self.band,
        )
        names = ("tau_min_ms", "tau_max_ms", "kappa_min", "kappa_max", "slope_per_s", "intercept", "band")
        bad = [f"{n} = {v}" for n, v in zip(names, vals) if not np.isfinite(v)]
        if bad:
            raise UncertaintySetError(f"{self.source}: not finite: {', '.join(bad)}")
        if not 0.0 < self.tau_min_ms <= self.tau_max_ms:
            raise UncertaintySetError(
                f"{self.source}: need 0 < tau_min_ms <= tau_max_ms, got [{self.tau_min_ms}, {self.tau_max_ms}]"
            )
        if not 0.0 < self.kappa_min <= self.kappa_max:
            raise UncertaintySetError(
                f"{self.source}: need 0 < kappa_min <= kappa_max, got [{self.kappa_min}, {self.kappa_max}]"
            )
        if self.band < 0:
            raise UncertaintySetError(f"{self.source}: band must be >= 0, got {self.band}")
        tau = np.linspace(self.tau_min_ms, self.tau_max_ms, 2001)
        lo, hi = self._raw_limits(tau)
        if np.any(lo > hi):
            bad = tau[lo > hi]
            raise UncertaintySetError(
                f"{self.source}: the band kappa = {self.slope_per_s} tau_s + {self.intercept} "
                f"+- {self.band} leaves [{self.kappa_min}, {self.kappa_max}] for tau in "
                f"[{bad.min():.3f}, {bad.max():.3f}] ms"
            )

    # -- construction -------------------------------------------------------------------
    @classmethod
    def paper(cls) -> UncertaintySet:
        """The paper's Table 1 and Eq. 4: tau in [7.27, 77.65] ms, kappa in [0.33, 1.86],
        kappa = 17.33 tau_s + 0.36 +- 0.2."""
        return cls(
            *paper.TAU_BAND_MS,
            *paper.KAPPA_BAND_C_PER_MW,
            **PAPER_CORRELATION,
            source="paper Table 1 and Eq. 4",
            sha256="",
        )

    @classmethod
    def from_models_json(cls, path) -> UncertaintySet:
        """Read ``summary.tau_ms``, ``summary.kappa`` and ``correlation`` of a models file.

        Raises
        ------
        UncertaintySetError
            Naming the file and the missing or invalid key.
        """
        from retherm.sysid import models_file  # not at the top: retherm.sysid imports scipy

        try:
            mf = models_file.read(path)
        except models_file.ModelsFileError as exc:
            if exc.kind == models_file.READ:
                raise UncertaintySetError(f"{exc.path}: cannot read models file: {exc.cause}") from exc
            raise UncertaintySetError(f"{exc.path}: not valid JSON: {exc.cause}") from exc

        def get(key: str) -> float:
            try:
                return mf.number(key)
            except models_file.ModelsFileError as exc:
                raise UncertaintySetError(str(exc)) from None

        for key in ("tau_ms", "kappa"):  # the band's edges must be sites the plant (and a real eye) can be
            for end in ("min", "max"):
                site = _core.ThermalSiteParams()
                setattr(site, "tau_ms" if key == "tau_ms" else "kappa_c_per_mw", get(f"summary.{key}.{end}"))
                try:
                    site.Validate()
                except ValueError as exc:
                    raise UncertaintySetError(f"{mf.path}: key 'summary.{key}.{end}': {exc}") from None
        return cls(
            tau_min_ms=get("summary.tau_ms.min"),
            tau_max_ms=get("summary.tau_ms.max"),
            kappa_min=get("summary.kappa.min"),
            kappa_max=get("summary.kappa.max"),
            slope_per_s=get("correlation.slope_per_s"),
            intercept=get("correlation.intercept"),
            band=get("correlation.band"),
            source=str(mf.path),
            sha256=mf.sha256,
        )

    # -- Eq. 4 --------------------------------------------------------------------------
    def centre_kappa(self, tau_ms=None, *, tau_s=None):
        """Eq. 4's line: the kappa of the band's centre, ``slope_per_s * tau_s + intercept``, degC/mW.

        Give the time constant in ms (`tau_ms`) or in s (`tau_s`), a number or an array; it is
        neither clipped to the band's tau range nor the result to its kappa range.
        """
        if (tau_ms is None) == (tau_s is None):
            raise TypeError("centre_kappa: give exactly one of tau_ms and tau_s")
        # tau_ms * 1e-3 and tau_s * 1.0 (exact) after the slope: the same arithmetic for either unit
        tau, s_per_unit = (tau_ms, 1e-3) if tau_s is None else (tau_s, 1.0)
        return self.slope_per_s * np.asarray(tau, dtype=float) * s_per_unit + self.intercept

    def correlation(self) -> dict:
        """Eq. 4's figures under the keys of a models file: ``slope_per_s``, ``intercept``, ``band``."""
        return {key: getattr(self, key) for key in CORRELATION_KEYS.values()}

    def config_correlation(self) -> dict:
        """Eq. 4's figures under the keys of the model-based config: ``slope_c_per_mw_s``, ...."""
        return correlation_to_config_keys(self.correlation())

    # -- geometry -----------------------------------------------------------------------
    def _raw_limits(self, tau_ms):
        centre = self.centre_kappa(tau_ms)
        lo = np.maximum(centre - self.band, self.kappa_min)
        hi = np.minimum(centre + self.band, self.kappa_max)
        return lo, hi

    def kappa_limits(self, tau_ms):
        """Lowest and highest kappa of the band at `tau_ms` (arrays)."""
        return self._raw_limits(np.clip(tau_ms, self.tau_min_ms, self.tau_max_ms))

    def kappa(self, tau_ms, s):
        """kappa at normalised band offset `s` in [0, 1] (0: lower edge)."""
        lo, hi = self.kappa_limits(tau_ms)
        return lo + np.clip(s, 0.0, 1.0) * (hi - lo)

    def grid(self, n_tau: int = 41, n_kappa: int = 5, log_tau: bool = True):
        """A grid over the band: arrays ``tau_ms, kappa`` of ``n_tau * n_kappa`` points.

        Tau is spaced logarithmically by default (the dynamics change with
        ``Ts / tau``); kappa uniformly between the band's edges at each tau.
        """
        if log_tau:
            tau = np.geomspace(self.tau_min_ms, self.tau_max_ms, n_tau)
        else:
            tau = np.linspace(self.tau_min_ms, self.tau_max_ms, n_tau)
        s = np.linspace(0.0, 1.0, n_kappa) if n_kappa > 1 else np.array([0.5])
        tt, ss = np.meshgrid(tau, s, indexing="ij")
        return tt.ravel(), self.kappa(tt.ravel(), ss.ravel())

    def corners(self):
        """The four corners of the band plus its centre: arrays ``tau_ms, kappa``."""
        tau = np.array(
            [
                self.tau_min_ms,
                self.tau_min_ms,
                self.tau_max_ms,
                self.tau_max_ms,
                np.sqrt(self.tau_min_ms * self.tau_max_ms),
            ]
        )
        s = np.array([0.0, 1.0, 0.0, 1.0, 0.5])
        return tau, self.kappa(tau, s)

    def polygon(self, n: int = 200):
        """Outline of the band in the (tau, kappa) plane, for plots."""
        tau = np.linspace(self.tau_min_ms, self.tau_max_ms, n)
        lo, hi = self.kappa_limits(tau)
        return np.r_[tau, tau[::-1], tau[:1]], np.r_[lo, hi[::-1], lo[:1]]

    def to_dict(self) -> dict:
        """Plain dict (for the config's provenance)."""
        return asdict(self)

    def describe(self) -> str:
        """One line: the set in words."""
        return (
            f"tau in [{self.tau_min_ms:g}, {self.tau_max_ms:g}] ms, kappa = "
            f"{self.slope_per_s:g} tau_s + {self.intercept:g} +- {self.band:g} clipped to "
            f"[{self.kappa_min:g}, {self.kappa_max:g}] degC/mW ({self.source})"
        )
