"""The plant family: the first-order thermal model sampled as the engine sees it.

Physics (the paper's Eq. 2): ``tau dT/dt = -dT + kappa P_L``.  The engine
steps at ``Ts = 1 ms`` on the mean of the ``n = 3`` OA samples of the last
period and applies its command at once, held for the next period.  The map
from power to averaged temperature is then exactly the paper's model with
``nk = 1``,

.. math::

    \\frac{y}{u} = q^{-1} \\frac{b_0 + b_1 q^{-1}}{1 + a_1 q^{-1}}, \\quad
    a = e^{-T_s/\\tau},\\; a_1 = -a,\\;
    c = \\frac{1}{n}\\sum_{m=1}^{n} e^{-m T_s / (n \\tau)},\\;
    b_0 = \\kappa (1 - c),\\; b_1 = c \\kappa (1 - a) - a b_0 .

In descending powers of z: ``G(z) = (b0 z + b1) / (z^2 + a1 z)``.  Both
``b0`` and ``b1`` are proportional to kappa, so kappa is a pure loop gain.

The uncertainty set is the band of the tau-kappa correlation (Eq. 4)

    kappa = slope_per_s * tau_s + intercept +- band,

clipped to ``[kappa_min, kappa_max]``, for tau in ``[tau_min, tau_max]``.
A point of the set is addressed by ``(tau_ms, s)`` with the normalised band
offset ``s`` in [0, 1]: ``kappa = lo(tau) + s (hi(tau) - lo(tau))``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from retherm import _core, paper
from retherm.plant_model import sampled_plant_coefficients, sampled_plant_polynomials

from .errors import UncertaintySetError

__all__ = ["TS_S", "UncertaintySet", "plant_coefficients", "plant_polynomials", "plant_tf"]

#: the engine's sample time, s
TS_S = 1e-3


def plant_coefficients(tau_ms, kappa_c_per_mw, ts_s: float = TS_S, oa_per_step: int = 3):
    """Coefficients ``(b0, b1, a1)`` of the sampled first-order plant.

    See :func:`retherm.plant_model.sampled_plant_coefficients`; raises
    :class:`UncertaintySetError` for a time constant that is not > 0.
    """
    try:
        return sampled_plant_coefficients(tau_ms, kappa_c_per_mw, ts_s, oa_per_step)
    except ValueError as e:
        raise UncertaintySetError(str(e)) from e


def plant_polynomials(
    tau_ms: float, kappa_c_per_mw: float, ts_s: float = TS_S, oa_per_step: int = 3, dead_time_us: float = 0.0
):
    """``(num, den)`` of the sampled plant in z, with a dead time (a fractional delay).

    See :func:`retherm.plant_model.sampled_plant_polynomials`; raises
    :class:`UncertaintySetError` for a time constant that is not > 0 or a dead
    time outside ``[0, Ts)``.
    """
    try:
        return sampled_plant_polynomials(tau_ms, kappa_c_per_mw, ts_s, oa_per_step, dead_time_us)
    except ValueError as e:
        raise UncertaintySetError(str(e)) from e


def plant_tf(tau_ms: float, kappa_c_per_mw: float, ts_s: float = TS_S, oa_per_step: int = 3, dead_time_us: float = 0.0):
    """The sampled plant as a python-control transfer function (dt in s), with a dead time."""
    import control

    num, den = plant_polynomials(tau_ms, kappa_c_per_mw, ts_s, oa_per_step, dead_time_us)
    return control.tf(num, den, ts_s)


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
        c = paper.CORRELATION
        return cls(
            *paper.TAU_BAND_MS,
            *paper.KAPPA_BAND_C_PER_MW,
            c["slope_c_per_mw_s"],
            c["intercept_c_per_mw"],
            c["band_c_per_mw"],
            "paper Table 1 and Eq. 4",
            "",
        )

    @classmethod
    def from_models_json(cls, path) -> UncertaintySet:
        """Read ``summary.tau_ms``, ``summary.kappa`` and ``correlation`` of a models file.

        Raises
        ------
        UncertaintySetError
            Naming the file and the missing or invalid key.
        """
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise UncertaintySetError(f"{path}: cannot read models file: {exc}") from exc
        try:
            doc = json.loads(raw)
        except ValueError as exc:
            raise UncertaintySetError(f"{path}: not valid JSON: {exc}") from exc

        def get(*keys):
            node = doc
            for i, k in enumerate(keys):
                if not isinstance(node, dict) or k not in node:
                    raise UncertaintySetError(f"{path}: missing key '{'.'.join(keys[: i + 1])}'")
                node = node[k]
            if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
                raise UncertaintySetError(f"{path}: key '{'.'.join(keys)}' is {node!r}, not a finite number")
            return float(node)

        for key in ("tau_ms", "kappa"):  # the band's edges must be sites the plant (and a real eye) can be
            for end in ("min", "max"):
                site = _core.ThermalSiteParams()
                setattr(site, "tau_ms" if key == "tau_ms" else "kappa_c_per_mw", get("summary", key, end))
                try:
                    site.Validate()
                except ValueError as exc:
                    raise UncertaintySetError(f"{path}: key 'summary.{key}.{end}': {exc}") from None
        return cls(
            tau_min_ms=get("summary", "tau_ms", "min"),
            tau_max_ms=get("summary", "tau_ms", "max"),
            kappa_min=get("summary", "kappa", "min"),
            kappa_max=get("summary", "kappa", "max"),
            slope_per_s=get("correlation", "slope_per_s"),
            intercept=get("correlation", "intercept"),
            band=get("correlation", "band"),
            source=str(path),
            sha256=hashlib.sha256(raw).hexdigest(),
        )

    # -- geometry -----------------------------------------------------------------------
    def _raw_limits(self, tau_ms):
        centre = self.slope_per_s * np.asarray(tau_ms, dtype=float) * 1e-3 + self.intercept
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
