"""The closed loops of one PID over many scenario plants, evaluated in batch.

For scenario plants ``G_i(z) = (b0 z + b1) / (z^2 + a1 z)`` (with a loop dead
time ``d``, the fractional delay ``kappa (n0 z^2 + n1 z + n2) / (z^2 (z - a))`` of
:func:`retherm.plant_model.sampled_plant_polynomials`) and the PID
``K(z)``, this module evaluates on the unit circle (vectorised over
scenarios and frequencies)

* ``S = 1 / (1 + G K)`` and ``m = [W_K K S, W_S S]^T``,
* the largest singular value of ``T_zw`` of Fig. 7 (see :mod:`.weights`):
  ``T_zw = m c^T`` is rank one, with ``c = [W_R, -c_d]`` (``c_d = 1`` for an
  output disturbance, ``G`` for an input one), so its singular vectors are
  ``u = m / |m|`` and ``v = conj(c) / |c|`` and ``sigma_max = |m| |c|``
  (``c = [-c_d]`` alone for ``channels="d"``),
* the gradient of ``sigma_max`` with respect to ``(Kp, Ti, Td)`` at fixed
  frequency from the singular vectors, ``d sigma = Re(u^H dT v)`` with
  ``dT = dm c^T``, ``d(K S) = S^2 dK`` and ``dS = -G S^2 dK``.  At a simple
  peak the frequency is stationary, so this is the gradient of the peak.

The closed-loop poles are the roots of ``den_G(z) z (z - 1) + num_G(z) n_K(z)``
(companion matrices, batched) and the fixed poles of the weights.
"""

from __future__ import annotations

import numpy as np

from .hinfnorm import peak_gains
from .pid import Pid
from .uncertainty import TS_S, plant_coefficients, plant_polynomials, plant_tf
from .weights import PAPER_WEIGHTS, Weights, closed_loop

__all__ = ["LoopFamily"]

#: frequencies below this are evaluated at it (K has a pole at z = 1), rad/sample
_W_FLOOR = 1e-10


class LoopFamily:
    """A PID's closed loops over a set of scenario plants.

    Parameters
    ----------
    tau_ms, kappa : array_like
        Scenario plants (same length).
    weights : Weights
    channels : {"d", "rd"}
        The performance channel (see :mod:`.weights`).
    disturbance : {"output", "input"}
    ts_s : float
    oa_per_step : int
    grid : array, optional
        Frequency grid (rad/sample) of the peak search (default
        :func:`.hinfnorm.default_grid`; a coarser one speeds up tuning, the
        pole angles and the zoom keep the global peak exact).
    iterations : int
        Zoom steps of the peak refinement.
    dead_time_us : float
        The loop's dead time (from a step's newest sample to the laser applying
        its command), us, in ``[0, Ts)``: what a lab's bridge costs.
    """

    def __init__(
        self,
        tau_ms,
        kappa,
        weights: Weights = PAPER_WEIGHTS,
        channels: str = "d",
        disturbance: str = "output",
        ts_s: float = TS_S,
        oa_per_step: int = 3,
        grid=None,
        iterations: int = 16,
        dead_time_us: float = 0.0,
    ):
        self.grid, self.iterations = grid, iterations
        self.dead_time_us = float(dead_time_us)
        if channels not in ("d", "rd"):
            raise ValueError(f"channels must be 'd' or 'rd', got {channels!r}")
        if disturbance not in ("output", "input"):
            raise ValueError(f"disturbance must be 'output' or 'input', got {disturbance!r}")
        self.tau_ms = np.atleast_1d(np.asarray(tau_ms, dtype=float))
        self.kappa = np.atleast_1d(np.asarray(kappa, dtype=float))
        if self.tau_ms.shape != self.kappa.shape:
            raise ValueError("tau_ms and kappa must have the same length")
        self.weights, self.channels, self.disturbance = weights, channels, disturbance
        self.ts_s, self.oa_per_step = ts_s, oa_per_step
        if self.dead_time_us == 0.0:
            b0, b1, a1 = plant_coefficients(self.tau_ms, self.kappa, ts_s, oa_per_step)
            num = np.stack([b0, b1], axis=1)
            den = np.stack([np.ones_like(a1), a1, np.zeros_like(a1)], axis=1)
        else:
            polys = [
                plant_polynomials(t, k, ts_s, oa_per_step, self.dead_time_us) for t, k in zip(self.tau_ms, self.kappa)
            ]
            num = np.array([p[0] for p in polys]).reshape(len(polys), -1)
            den = np.array([p[1] for p in polys]).reshape(len(polys), -1)
        self.num, self.den = num, den  # (n_s, degree + 1), descending powers of z
        self._weight_poles = np.concatenate(
            [np.roots(weights.ws_den), np.roots(weights.wk_den)]
            + ([np.roots(weights.wr_den)] if channels == "rd" else [])
        )

    def __len__(self):
        return self.tau_ms.size

    # -- frequency responses -------------------------------------------------------------
    @staticmethod
    def _polyval(coeffs, z):
        """Per scenario ``coeffs[i]`` (descending) at ``z[i, :]``."""
        out = np.zeros_like(z)
        for j in range(coeffs.shape[1]):
            out = out * z + coeffs[:, j : j + 1]
        return out

    def plant_response(self, z):
        """``G_i(z)`` for ``z`` of shape (n_s, k)."""
        return self._polyval(self.num, z) / self._polyval(self.den, z)

    def _parts(self, pid: Pid, w, need_grad: bool):
        z = np.exp(1j * np.maximum(w, _W_FLOOR))
        g = self.plant_response(z)
        k, dk = pid.response(z)
        ws, wk, wr = self.weights.response(z)
        s = 1.0 / (1.0 + g * k)
        m1, m2 = wk * k * s, ws * s
        cd = np.ones_like(g) if self.disturbance == "output" else g
        c_abs2 = np.abs(cd) ** 2
        if self.channels == "rd":
            c_abs2 = c_abs2 + np.abs(wr) ** 2
        m_abs = np.sqrt(np.abs(m1) ** 2 + np.abs(m2) ** 2)
        sigma = m_abs * np.sqrt(c_abs2)
        if not need_grad:
            return sigma, None
        s2dk = (s * s)[..., None] * dk
        dm1 = wk[..., None] * s2dk
        dm2 = -(ws * g)[..., None] * s2dk
        dsig = (
            np.real(np.conj(m1)[..., None] * dm1 + np.conj(m2)[..., None] * dm2) * (np.sqrt(c_abs2) / m_abs)[..., None]
        )
        return sigma, dsig

    def sigma(self, pid: Pid, w):
        """``sigma_max(T_zw(e^{jw}))`` for ``w`` of shape (n_s, k), rad/sample."""
        return self._parts(pid, np.asarray(w, dtype=float), False)[0]

    def sigma_grad(self, pid: Pid, w):
        """``sigma_max`` and its gradient ``d/d[Kp, Ti, Td]`` (last axis) at fixed ``w``."""
        return self._parts(pid, np.asarray(w, dtype=float), True)

    def sensitivity(self, pid: Pid, w):
        """``S(e^{jw})`` and ``K S(e^{jw})`` for ``w`` of shape (n_s, k)."""
        z = np.exp(1j * np.maximum(np.asarray(w, dtype=float), _W_FLOOR))
        g = self.plant_response(z)
        k, _ = pid.response(z)
        s = 1.0 / (1.0 + g * k)
        return s, k * s

    # -- poles -----------------------------------------------------------------------------
    def loop_poles(self, pid: Pid):
        """Closed-loop poles of the feedback loop, (n_s, order): the roots of
        ``den_G(z) den_K(z) + num_G(z) num_K(z)`` (batched companion matrices)."""
        num_k, den_k = pid.tf_coefficients()
        n = self.den.shape[1] + den_k.size - 1  # coefficients of the characteristic polynomial
        coeffs = np.zeros((len(self), n))
        for j, c in enumerate(den_k):  # den_G * den_K
            coeffs[:, j : j + self.den.shape[1]] += c * self.den
        off = n - (self.num.shape[1] + num_k.size - 1)
        for j, c in enumerate(num_k):  # + num_G * num_K, aligned at the lowest power
            coeffs[:, off + j : off + j + self.num.shape[1]] += c * self.num
        # the plant's denominator ends in z^m (pure delays) and den_K in z: drop common roots at 0 only when
        # the whole polynomial ends in zeros (a root at z = 0 is stable and adds nothing to the radius)
        while coeffs.shape[1] > 2 and np.all(coeffs[:, -1] == 0.0):
            coeffs = coeffs[:, :-1]
        order = coeffs.shape[1] - 1
        comp = np.zeros((len(self), order, order))
        comp[:, 0, :] = -coeffs[:, 1:] / coeffs[:, :1]
        for j in range(1, order):
            comp[:, j, j - 1] = 1.0
        return np.linalg.eigvals(comp)

    def spectral_radius(self, pid: Pid):
        """Largest closed-loop pole modulus per scenario, (n_s,)."""
        return np.max(np.abs(self.loop_poles(pid)), axis=1)

    # -- norms -----------------------------------------------------------------------------
    def peaks(self, pid: Pid, n_peaks: int = 3, grid=None, iterations: int | None = None):
        """Highest local peaks of ``sigma_max`` per scenario (batched grid + zoom).

        Returns
        -------
        values, freqs : ndarray (n_s, n_peaks)
            Peak gains (``inf`` for an unstable loop) and frequencies, rad/sample.
        """
        poles = self.loop_poles(pid)
        unstable = np.max(np.abs(poles), axis=1) >= 1.0
        allp = np.concatenate(
            [poles, np.broadcast_to(self._weight_poles, (len(self), self._weight_poles.size))], axis=1
        )
        vals, freqs = peak_gains(
            lambda w: self.sigma(pid, w),
            len(self),
            poles=allp,
            grid=self.grid if grid is None else grid,
            n_peaks=n_peaks,
            iterations=self.iterations if iterations is None else iterations,
        )
        vals = np.where(unstable[:, None], np.inf, vals)
        return vals, freqs

    def norms(self, pid: Pid, **kwargs):
        """H-infinity norm per scenario and its peak frequency (rad/sample), (n_s,) each."""
        vals, freqs = self.peaks(pid, n_peaks=kwargs.pop("n_peaks", 2), **kwargs)
        return vals[:, 0], freqs[:, 0]

    def sensitivity_peaks(self, pid: Pid):
        """``||S||_inf`` and ``||K S||_inf`` per scenario, (n_s,) each."""
        poles = self.loop_poles(pid)
        ms, _ = peak_gains(lambda w: np.abs(self.sensitivity(pid, w)[0]), len(self), poles=poles, n_peaks=2)
        mks, _ = peak_gains(lambda w: np.abs(self.sensitivity(pid, w)[1]), len(self), poles=poles, n_peaks=2)
        unstable = np.max(np.abs(poles), axis=1) >= 1.0
        return np.where(unstable, np.inf, ms[:, 0]), np.where(unstable, np.inf, mks[:, 0])

    def gradient(self, pid: Pid, freqs):
        """Gradient ``d sigma_max / d[Kp, Ti, Td]`` at the given peak frequencies.

        Parameters
        ----------
        freqs : array (n_s, n_peaks), rad/sample

        Returns
        -------
        ndarray (n_s, n_peaks, 3)
        """
        return self.sigma_grad(pid, freqs)[1]

    # -- exact reference -------------------------------------------------------------------
    def state_space(self, i: int, pid: Pid):
        """``T_zw`` of scenario `i` as a python-control state-space system (for ab13dd)."""
        g = plant_tf(self.tau_ms[i], self.kappa[i], self.ts_s, self.oa_per_step, self.dead_time_us)
        return closed_loop(g, pid, self.weights, self.disturbance, self.channels)

    def subset(self, idx) -> LoopFamily:
        """The family restricted to the scenarios `idx`."""
        idx = np.atleast_1d(idx)
        return LoopFamily(
            self.tau_ms[idx],
            self.kappa[idx],
            self.weights,
            self.channels,
            self.disturbance,
            self.ts_s,
            self.oa_per_step,
            self.grid,
            self.iterations,
            self.dead_time_us,
        )
