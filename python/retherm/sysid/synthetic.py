"""Synthetic retina data sets following the paper's protocol.

Each data set is one irradiation site:

* **site** ``(tau, kappa)``: ``tau`` log-normal with the mean and standard
  deviation of the paper's Table 1 (23.94 +- 13.81 ms), truncated to
  [6, 80] ms; ``kappa = 17.33 / s * tau + 0.36 + r`` (the paper's Eq. 4) with
  ``r`` normal, standard deviation ``kappa_scatter`` (0.07 degC/mW),
  truncated to +-0.2 (the paper's band), and ``kappa >= 0.25``.
* **input**: 10 ms at 0 mW (OA calibration), then 20 ms at ``P1`` and 20 ms
  at ``P2`` (a two-level step), each level uniform in [15, 55] mW and the two
  at least 8 mW apart, so ``P2`` is above or below ``P1`` about equally
  often.  (The paper's Fig. 3 shows two-level steps of varying height; the
  exact levels are not given, so these are assumptions.)
* **plant**: ``tau dT/dt = -dT + kappa P`` integrated exactly at 3 kHz
  with the power held over each millisecond; the 1 kHz measurement ``y[k]``
  is the mean of the three OA samples of millisecond ``k-1 .. k`` (the
  engine's timing), so the exact discrete model is
  ``q^-1 (b0 + b1 q^-1) / (1 - a q^-1)`` (docs/engine.md).
* **noise**: coloured, ``v = (1 + c q^-1) / (1 + d q^-1) e`` with
  ``c`` uniform in [0, 0.5], ``d`` uniform in [-0.85, -0.5] (low-pass,
  correlated over a few ms) and ``e`` white Gaussian scaled so that the
  stationary standard deviation of ``v`` is ``noise_std_c``.  By default
  ``noise_std_c = r * std(noise-free record)`` with the relative level ``r``
  normal (mean 0.095, std 0.018, truncated to [0.05, 0.15]): the noise of the
  OA temperature grows with the signal, and ``BFR ~ 100 (1 - r)`` then lands
  in the paper's 84-96 % (the level was chosen for that; it is an
  assumption about the lab's data, not a measurement).  The noise filter is
  run from a 200-sample burn-in, so the noise is stationary from the first
  sample (it does not start at rest).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from retherm.band import UncertaintySet
from retherm.plant_model import sampled_plant_coefficients

__all__ = [
    "Site",
    "draw_sites",
    "two_level_input",
    "simulate_plant",
    "exact_discrete_model",
    "coloured_noise",
    "generate",
]

TS_S = 1e-3


@dataclass
class Site:
    """One synthetic data set: the truth and the record."""

    name: str
    tau_s: float
    kappa: float
    p1_mw: float
    p2_mw: float
    noise_std_c: float
    noise_c: float
    noise_d: float
    t_ms: np.ndarray
    power_mw: np.ndarray
    delta_t_c: np.ndarray
    clean_c: np.ndarray


def draw_sites(n: int, rng: np.random.Generator, kappa_scatter: float = 0.07):
    """Draw ``n`` sites ``(tau_s, kappa)`` matching Table 1 and Eq. 4."""
    mean, std = 23.94e-3, 13.81e-3
    s2 = np.log1p((std / mean) ** 2)
    mu = np.log(mean) - s2 / 2
    tau = np.empty(n)
    k = 0
    while k < n:
        cand = rng.lognormal(mu, np.sqrt(s2), size=2 * (n - k))
        cand = cand[(cand >= 6e-3) & (cand <= 80e-3)]
        take = min(cand.size, n - k)
        tau[k : k + take] = cand[:take]
        k += take
    band = UncertaintySet.paper()
    r = np.clip(rng.normal(0.0, kappa_scatter, n), -band.band, band.band)
    kappa = np.maximum(band.centre_kappa(tau_s=tau) + r, 0.25)
    return tau, kappa


def two_level_input(p1_mw: float, p2_mw: float, n_rest: int = 10, n_step: int = 20) -> np.ndarray:
    """The protocol's input: ``n_rest`` ms at 0, ``n_step`` at ``p1``, ``n_step`` at ``p2``."""
    return np.concatenate([np.zeros(n_rest), np.full(n_step, p1_mw), np.full(n_step, p2_mw)])


def simulate_plant(
    tau_s: float, kappa: float, power_mw: np.ndarray, ts_s: float = TS_S, oversample: int = 3
) -> np.ndarray:
    """Exact first-order plant sampled by ``oversample`` OA pulses per period.

    The ODE is integrated exactly at ``oversample / ts`` with the power held
    over each period; ``y[k]`` is the mean of the OA samples inside period
    ``k-1 .. k`` (``y[0] = 0``: the record starts at rest).
    """
    h = ts_s / oversample
    a = np.exp(-h / tau_s)
    x = 0.0
    y = np.zeros(len(power_mw))
    for k in range(1, len(power_mw)):
        acc = 0.0
        for _ in range(oversample):
            x = a * x + kappa * (1.0 - a) * power_mw[k - 1]
            acc += x
        y[k] = acc / oversample
    return y


def exact_discrete_model(tau_s: float, kappa: float, ts_s: float = TS_S, oversample: int = 3):
    """``(b0, b1, a)`` of ``q^-1 (b0 + b1 q^-1) / (1 - a q^-1)`` (docs/engine.md)."""
    b0, b1, a1 = sampled_plant_coefficients(tau_s * 1e3, kappa, ts_s, oversample)
    return float(b0), float(b1), -float(a1)


def coloured_noise(n: int, rng: np.random.Generator, std: float, c: float, d: float, burn_in: int = 200) -> np.ndarray:
    """Stationary ARMA(1,1) noise ``(1 + c q^-1)/(1 + d q^-1) e`` with std ``std``."""
    e = rng.standard_normal(n + burn_in)
    v = signal.lfilter([1.0, c], [1.0, d], e)[burn_in:]
    # stationary variance of the ARMA(1,1): (1 + c^2 - 2 c d) / (1 - d^2)
    gain = np.sqrt((1 + c * c - 2 * c * d) / (1 - d * d))
    return v * (std / gain)


def generate(
    n_sets: int, seed: int, *, noise: bool = True, noise_std_c: float | None = None, kappa_scatter: float = 0.07
) -> list[Site]:
    """Generate ``n_sets`` synthetic sites (reproducible from ``seed``).

    Parameters
    ----------
    n_sets : int
    seed : int
    noise : bool, default True
        False gives noise-free records (exact model).
    noise_std_c : float, optional
        Fixed noise standard deviation (degC) instead of the random default.
    kappa_scatter : float
        Standard deviation of kappa about Eq. 4 (degC/mW).
    """
    rng = np.random.default_rng(seed)
    tau, kappa = draw_sites(n_sets, rng, kappa_scatter)
    sites = []
    for i in range(n_sets):
        while True:
            p1, p2 = rng.uniform(15.0, 55.0, 2)
            if abs(p1 - p2) >= 8.0:
                break
        u = two_level_input(round(p1, 2), round(p2, 2))
        clean = simulate_plant(tau[i], kappa[i], u)
        r = float(np.clip(rng.normal(0.095, 0.018), 0.05, 0.15))
        std = noise_std_c if noise_std_c is not None else r * float(np.std(clean))
        c = rng.uniform(0.0, 0.5)
        d = rng.uniform(-0.85, -0.5)
        v = coloured_noise(u.size, rng, std, c, d) if noise else np.zeros(u.size)
        sites.append(
            Site(
                name=f"site_{i:04d}",
                tau_s=float(tau[i]),
                kappa=float(kappa[i]),
                p1_mw=float(u[10]),
                p2_mw=float(u[-1]),
                noise_std_c=std if noise else 0.0,
                noise_c=c,
                noise_d=d,
                t_ms=np.arange(u.size, dtype=float),
                power_mw=u,
                delta_t_c=clean + v,
                clean_c=clean,
            )
        )
    return sites
