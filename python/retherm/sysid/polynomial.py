"""Polynomial (ARX/OE/ARMAX/BJ) model: orders, parameters, physical meaning.

The convention is the usual one (Ljung 1999, MATLAB's ``idpoly``)::

    A(q) y(t) = B(q) / F(q) u(t - nk) + C(q) / D(q) e(t)

with ``q^-1`` the backward shift, ``A, C, D, F`` monic
(``A = 1 + a1 q^-1 + ... + a_na q^-na``) and
``B = b0 + b1 q^-1 + ... + b_{nb-1} q^-(nb-1)`` (``nb`` counts the
coefficients of ``B``, as in MATLAB; the delay ``nk`` is kept apart, ``B``
holds no leading zeros).  The paper's site model, a first-order lag measured
as the mean of three OA samples per millisecond, is ``nb = 2, nf = 1
(or na = 1), nk = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .filtering import lfilter_batch, polymul_batch, shift

__all__ = [
    "Orders",
    "STRUCTURES",
    "make_orders",
    "PolynomialModel",
    "physical_parameters",
    "best_fit_rate",
]


class Orders(NamedTuple):
    """Orders of a polynomial model (MATLAB's ``[na nb nc nd nf nk]``)."""

    na: int = 0
    nb: int = 1
    nc: int = 0
    nd: int = 0
    nf: int = 0
    nk: int = 1

    @property
    def n_params(self) -> int:
        """Number of free model parameters (initial-state terms excluded)."""
        return self.na + self.nb + self.nc + self.nd + self.nf

    @property
    def n_excluded(self) -> int:
        """Samples without a full regressor, ``max(na, nb + nk - 1)``: those
        ``ic="exclude"`` leaves out of the criterion (the regression convention
        of MATLAB's and Octave's ``arx``)."""
        return max(self.na, self.nb + self.nk - 1)

    @property
    def names(self) -> list[str]:
        """Parameter names in the packing order ``a, b, c, d, f``."""
        out = [f"a{k}" for k in range(1, self.na + 1)]
        out += [f"b{k}" for k in range(self.nb)]
        out += [f"c{k}" for k in range(1, self.nc + 1)]
        out += [f"d{k}" for k in range(1, self.nd + 1)]
        out += [f"f{k}" for k in range(1, self.nf + 1)]
        return out

    def slices(self) -> dict[str, slice]:
        """Slices of the packed parameter vector for ``a b c d f``."""
        out, i = {}, 0
        for key, n in zip("abcdf", (self.na, self.nb, self.nc, self.nd, self.nf)):
            out[key] = slice(i, i + n)
            i += n
        return out

    def ic_sizes(self, ic: str) -> tuple[int, int]:
        """Numbers of initial-state terms ``(n_p, n_r)`` for ``ic``.

        ``n_p`` terms are the free response of ``1/F`` (seen through the
        noise filter), ``n_r`` the free response of the ``A`` presample and of
        the noise model ``C/D``; see :mod:`retherm.sysid.pem`. None for
        ``"zero"`` and ``"exclude"`` (which drops the first :attr:`n_excluded`
        samples instead).
        """
        if ic in ("zero", "exclude"):
            return 0, 0
        return self.nf, max(self.na + self.nd, self.nc)


#: structures, the orders each may use, and the paper's default orders
STRUCTURES: dict[str, dict[str, int]] = {
    "arx": {"na": 1, "nb": 2, "nk": 1},
    "oe": {"nb": 2, "nf": 1, "nk": 1},
    "armax": {"na": 1, "nb": 2, "nc": 1, "nk": 1},
    "bj": {"nb": 2, "nc": 1, "nd": 1, "nf": 1, "nk": 1},
}


def make_orders(structure: str, **orders: int | None) -> Orders:
    """Orders for ``structure`` from its defaults and the given overrides.

    Parameters
    ----------
    structure : {"arx", "oe", "armax", "bj"}
        Model structure.
    **orders
        Any of ``na nb nc nd nf nk``; ``None`` keeps the default.  An order
        that the structure does not have (e.g. ``nf`` for ARX) must be absent,
        ``None`` or 0.

    Returns
    -------
    Orders

    Raises
    ------
    ValueError
        Unknown structure, an order the structure does not have, or a
        negative / impossible order.
    """
    key = structure.lower()
    if key not in STRUCTURES:
        raise ValueError(f"unknown structure {structure!r}; expected one of {sorted(STRUCTURES)}")
    spec = dict(STRUCTURES[key])
    for name, value in orders.items():
        if name not in Orders._fields:
            raise ValueError(f"unknown order {name!r}")
        if value is None:
            continue
        value = int(value)
        if name not in spec:
            if value != 0:
                raise ValueError(f"structure {key!r} has no order {name!r} (got {value})")
            continue
        spec[name] = value
    out = Orders(**{n: spec.get(n, 0) for n in Orders._fields})
    if min(out) < 0:
        raise ValueError(f"orders must be >= 0, got {out}")
    if out.nb < 1:
        raise ValueError("nb must be >= 1 (B needs at least one coefficient)")
    return out


def physical_parameters(
    A: np.ndarray, B: np.ndarray, F: np.ndarray, ts_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time constant, static gain and dominant pole of stacked models.

    ``tau = -ts / ln|p|`` with ``p`` the dominant (largest-modulus) pole of
    ``B / (A F)``, and ``kappa = B(1) / (A(1) F(1))`` the static gain.

    Parameters
    ----------
    A, F : ndarray, shape (N, n + 1)
        Monic denominators.
    B : ndarray, shape (N, nb)
        Numerators.
    ts_s : float
        Sample time in seconds.

    Returns
    -------
    tau_s, kappa, pole : ndarray, shape (N,)
        ``tau_s`` is ``inf`` for poles on or outside the unit circle and
        ``nan`` for models without poles; ``pole`` is complex.
    """
    den = polymul_batch(A, F)
    n = den.shape[1] - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = B.sum(axis=1) / den.sum(axis=1)
        if n == 0:
            pole = np.full(den.shape[0], np.nan + 0j)
        elif n == 1:
            pole = (-den[:, 1]).astype(complex)
        else:
            comp = np.zeros((den.shape[0], n, n))
            comp[:, 0, :] = -den[:, 1:]
            idx = np.arange(n - 1)
            comp[:, idx + 1, idx] = 1.0
            roots = np.linalg.eigvals(comp)
            pole = roots[np.arange(den.shape[0]), np.argmax(np.abs(roots), axis=1)]
        mod = np.abs(pole)
        tau = np.where(mod < 1.0, -ts_s / np.log(mod), np.inf)
        tau = np.where(np.isnan(mod), np.nan, tau)
    return tau, kappa, pole


def best_fit_rate(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """Best fit rate in percent, ``max(0, 1 - ||y - yhat|| / ||y - mean y||) * 100``.

    Works on the last axis, so stacks of records give one BFR each.
    """
    y = np.asarray(y, dtype=float)
    num = np.linalg.norm(y - y_hat, axis=-1)
    den = np.linalg.norm(y - y.mean(axis=-1, keepdims=True), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        bfr = np.maximum(0.0, 1.0 - num / den) * 100.0
    return np.where(den > 0, bfr, 0.0)


def _as_row(p: np.ndarray) -> np.ndarray:
    return np.atleast_2d(np.asarray(p, dtype=float))


@dataclass
class PolynomialModel:
    """An identified polynomial model of one data set.

    Attributes
    ----------
    structure : str
        ``"arx"``, ``"oe"``, ``"armax"`` or ``"bj"``.
    A, B, C, D, F : ndarray
        Polynomial coefficients in ``q^-1``; ``A C D F`` monic (``[1.0]``
        when absent), ``B = [b0, ..., b_{nb-1}]`` without delay zeros.
    nk : int
        Input delay in samples.
    ts_s : float
        Sample time in seconds.
    ic : {"zero", "estimate", "exclude"}
        Initial-condition convention the fit used: ``"zero"`` - the record
        starts at rest (all filter states zero); ``"estimate"`` - the initial
        state was estimated together with the parameters; ``"exclude"`` (ARX)
        - nothing assumed before the record, the regression starts after its
        first ``max(na, nb + nk - 1)`` samples.
    x0 : ndarray
        Estimated initial-state coefficients (empty for ``ic="zero"`` and
        ``"exclude"``).
    cov : ndarray or None
        Covariance of the parameters ``a, b, c, d, f`` (packing order of
        :attr:`Orders.names`), ``sigma^2 (J^T J)^-1`` at the optimum.
    noise_variance : float
        Estimated innovation variance ``sum(e^2) / (N - n_theta)``.
    n_samples : int
        Prediction errors in the criterion ``N`` (the record's length, less
        the excluded samples for ``ic="exclude"``).
    bfr : float
        Best fit rate (%) of the simulated output on the estimation data.
    tau_ms, kappa : float
        Time constant (ms) and static gain (degC/mW for the retina data).
    tau_std_ms, kappa_std, tau_kappa_cov_ms : float
        Standard deviations from the delta method and the covariance of
        ``tau`` (ms) and ``kappa``.
    flags : list of str
        Reasons this model should not be trusted (e.g. poorly determined
        ``tau``); empty for a good model.
    """

    structure: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    F: np.ndarray
    nk: int
    ts_s: float
    ic: str = "zero"
    x0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cov: np.ndarray | None = None
    noise_variance: float = float("nan")
    bfr: float = float("nan")
    tau_ms: float = float("nan")
    kappa: float = float("nan")
    tau_std_ms: float = float("nan")
    kappa_std: float = float("nan")
    tau_kappa_cov_ms: float = float("nan")
    pole: complex = complex("nan")
    name: str = ""
    n_samples: int = 0
    iterations: int = 0
    converged: bool = True
    cost: float = float("nan")
    flags: list[str] = field(default_factory=list)

    # ------------------------------------------------------------------ orders
    @property
    def orders(self) -> Orders:
        """The model's orders."""
        return Orders(
            na=len(self.A) - 1,
            nb=len(self.B),
            nc=len(self.C) - 1,
            nd=len(self.D) - 1,
            nf=len(self.F) - 1,
            nk=self.nk,
        )

    @property
    def params(self) -> np.ndarray:
        """Packed free parameters ``[a, b, c, d, f]``."""
        return np.concatenate([self.A[1:], self.B, self.C[1:], self.D[1:], self.F[1:]])

    @property
    def aic(self) -> float:
        """Akaike's criterion ``T ln(2 V / T) + 2 p`` of the prediction errors."""
        n_par = self.orders.n_params + self.x0.size
        return float(self.n_samples * np.log(2.0 * self.cost / self.n_samples) + 2.0 * n_par)

    @property
    def tau_s(self) -> float:
        """Time constant in seconds."""
        return self.tau_ms * 1e-3

    @property
    def tau_ci_ms(self) -> tuple[float, float]:
        """Approximate 95 % confidence interval of ``tau`` in ms."""
        return (self.tau_ms - 1.96 * self.tau_std_ms, self.tau_ms + 1.96 * self.tau_std_ms)

    @property
    def kappa_ci(self) -> tuple[float, float]:
        """Approximate 95 % confidence interval of ``kappa``."""
        return (self.kappa - 1.96 * self.kappa_std, self.kappa + 1.96 * self.kappa_std)

    @property
    def ok(self) -> bool:
        """True when no flag was raised."""
        return not self.flags

    # -------------------------------------------------------------- behaviour
    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Noise-free output ``B / (A F) u(t - nk)`` from zero initial state.

        Parameters
        ----------
        u : array_like, shape (T,)
            Input (mW).

        Returns
        -------
        ndarray, shape (T,)
        """
        u = np.asarray(u, dtype=float)[None, None, :]
        den = polymul_batch(_as_row(self.A), _as_row(self.F))
        return lfilter_batch(_as_row(self.B), den, shift(u, self.nk))[0, 0]

    def predict(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One-step-ahead prediction ``y - e`` from zero initial state."""
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        A, B, C, D, F = (_as_row(p) for p in (self.A, self.B, self.C, self.D, self.F))
        ya = lfilter_batch(A, np.ones((1, 1)), y[None, None])
        w = lfilter_batch(B, F, shift(u[None, None], self.nk))
        e = lfilter_batch(D, C, ya - w)
        return y - e[0, 0]

    def to_control(self):
        """Plant ``G(z) = z^-nk B / (A F)`` as a python-control transfer function.

        Returns
        -------
        control.TransferFunction
            Discrete time, ``dt = ts_s``.
        """
        return _tf(np.concatenate([np.zeros(self.nk), self.B]), np.convolve(self.A, self.F), self.ts_s)

    def noise_to_control(self):
        """Noise model ``H(z) = C / (A D)`` as a python-control transfer function."""
        return _tf(self.C, np.convolve(self.A, self.D), self.ts_s)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (polynomials as lists, units in the keys)."""

        def clean(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return {
            "structure": self.structure,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "F": self.F.tolist(),
            "nk": int(self.nk),
            "ts_s": float(self.ts_s),
            "ic": self.ic,
            "bfr": clean(self.bfr),
            "tau_ms": clean(self.tau_ms),
            "kappa": clean(self.kappa),
            "tau_std_ms": clean(self.tau_std_ms),
            "kappa_std": clean(self.kappa_std),
            "tau_ci_ms": [clean(v) for v in self.tau_ci_ms],
            "kappa_ci": [clean(v) for v in self.kappa_ci],
            "noise_variance": clean(self.noise_variance),
            "aic": clean(self.aic) if self.cost > 0 else None,
            "iterations": int(self.iterations),
            "converged": bool(self.converged),
            "flags": list(self.flags),
        }


def _tf(num_qinv: np.ndarray, den_qinv: np.ndarray, dt: float):
    """Transfer function from coefficients in ``q^-1`` (same length padding)."""
    import control

    n = max(len(num_qinv), len(den_qinv))
    num = np.concatenate([num_qinv, np.zeros(n - len(num_qinv))])
    den = np.concatenate([den_qinv, np.zeros(n - len(den_qinv))])
    # multiplying both by z^(n-1) turns q^-1 coefficients into z coefficients
    nz = np.flatnonzero(num)
    num = num[nz[0] :] if len(nz) else np.zeros(1)
    return control.tf(num, den, dt)
