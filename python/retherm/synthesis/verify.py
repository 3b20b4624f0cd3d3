"""Verification of a controller over the whole band.

* Robust stability, exact per tau: kappa enters as a pure gain,
  ``G = kappa G_1(tau)``, so for each tau the closed loop
  ``D(z) + kappa N_1(z)`` (``D = z (z + a1) z (z - 1)``, ``N_1 = (b0' z +
  b1') n_K(z)`` per unit kappa) loses stability only at a *critical gain*
  where a root crosses the unit circle.  On ``|z| = 1`` this needs
  ``Im(D(z) conj(N_1(z))) = 0``, i.e. a root on the unit circle of the
  polynomial ``R(z) = z D(z) N_1rev(z) - D_rev(z) N_1(z)`` (``rev``:
  reversed coefficients); the critical gains are the real positive values
  ``-D(z) / N_1(z)`` there.  The band ``[lo(tau), hi(tau)]`` is robustly
  stable iff it holds no critical gain and one point of it is stable.
  Tau is swept on a dense grid and the smallest gain ratio refined by
  bounded scalar minimisation.
* Gain, phase and delay margins from the same kind of exact polynomial
  conditions (unit-circle roots), ``Ms = ||S||_inf`` and ``||KS||_inf``
  (batched peak evaluation), over a grid of the band.
* Closed-loop shots through the C++ engine (``retherm._core``): power
  limit, anti-windup, averaging, prefilter, on a dense grid of the band and
  aims; worst rise, worst overshoot and the T_ratio range, for the true site
  temperature and for the measured (3-sample averaged OA) one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from .family import LoopFamily
from .pid import Pid
from .uncertainty import TS_S, UncertaintySet, plant_polynomials

__all__ = [
    "critical_gains",
    "loop_crossovers",
    "RobustStability",
    "robust_stability",
    "Margins",
    "margins",
    "TimeDomain",
    "time_domain",
    "engine_config",
]


def _loop_polynomials(pid: Pid, tau_ms: float, kappa: float, ts_s: float, oa_per_step: int, dead_time_us: float):
    """``D = den_G den_K`` and ``N = num_G num_K`` of the loop ``L = N / D``, descending powers of z."""
    num_g, den_g = plant_polynomials(tau_ms, kappa, ts_s, oa_per_step, dead_time_us)
    num_k, den_k = pid.tf_coefficients()
    return np.polymul(den_g, den_k), np.polymul(num_g, num_k)


def _zeros_on_circle(roots, f, loose: float = 1e-2) -> np.ndarray:
    """The angles in [0, pi] of the zeros of the real function `f(w)` on the unit
    circle next to the angles of `roots` (the roots of a polynomial whose
    unit-circle roots they are).

    ``np.roots`` puts a unit-circle root up to ~1e-3 off the circle when the
    polynomial is badly conditioned (a dead time's tiny last coefficient gives
    a root near 0 and its reciprocal near infinity): each root within `loose`
    of the circle is a candidate, and the zero of `f` is solved for (brentq) in
    a small bracket around its angle; a candidate whose bracket holds no sign
    change is not on the circle.
    """
    out = []
    for r in roots[np.abs(np.abs(roots) - 1.0) < loose]:
        w0 = float(abs(np.angle(r)))
        h = max(1e-9, 0.02 * min(w0, np.pi - w0), 4.0 * abs(abs(r) - 1.0))
        a, b = max(0.0, w0 - h), min(np.pi, w0 + h)
        fa, fb = f(a), f(b)
        if not (np.isfinite(fa) and np.isfinite(fb)):
            continue
        if fa == 0.0 or fb == 0.0:
            out.append(a if fa == 0.0 else b)
        elif np.sign(fa) != np.sign(fb):
            out.append(brentq(f, a, b, xtol=1e-15, rtol=1e-15, maxiter=200))
    return np.unique(np.round(np.array(out), 12))


def critical_gains(
    pid: Pid, tau_ms: float, ts_s: float = TS_S, oa_per_step: int = 3, tol: float = 1e-7, dead_time_us: float = 0.0
) -> np.ndarray:
    """The kappa > 0 at which a closed-loop pole lies on the unit circle, sorted.

    Parameters
    ----------
    pid : Pid
    tau_ms : float
    tol : float
        Distance from the unit circle within which a root of ``R`` counts.
    dead_time_us : float
        The loop's dead time, us (a fractional delay, ``[0, Ts)``).
    """
    d, n1 = _loop_polynomials(pid, tau_ms, 1.0, ts_s, oa_per_step, dead_time_us)
    n1 = np.r_[np.zeros(len(d) - 1 - len(n1)), n1] if len(n1) < len(d) - 1 else n1
    # on |z| = 1: conj(N1(z)) = z^-m N1rev(z), conj(D(z)) = z^-n Drev(z) (n, m their degrees), so
    # Im(D conj(N1)) = 0 iff z^(n-m) D N1rev - Drev N1 = 0
    shift = (len(d) - 1) - (len(n1) - 1)
    r = np.polysub(np.polymul(np.r_[d, np.zeros(shift)], n1[::-1]), np.polymul(d[::-1], n1))
    roots = np.roots(np.trim_zeros(r, "f")) if np.any(r) else np.array([])
    if dead_time_us == 0.0:  # the polynomial is well conditioned: its roots are exact
        roots = roots[np.abs(np.abs(roots) - 1.0) < tol * 1e3]
    else:

        def im(w):
            z = np.exp(1j * w)
            return float(np.imag(np.polyval(d, z) * np.conj(np.polyval(n1, z))))

        w = _zeros_on_circle(roots, im)
        roots = np.r_[np.exp(1j * w), np.exp(-1j * w[(w > 0) & (w < np.pi)])]
    gains = []
    for z in roots:
        nz = np.polyval(n1, z)
        if abs(nz) < 1e-14:
            continue
        k = -np.polyval(d, z) / nz
        if abs(k.imag) <= 1e-6 * max(1.0, abs(k.real)) and k.real > 1e-9:
            gains.append(k.real)
    # the integrator root z = 1 gives kappa = 0; z = -1 and complex pairs give the rest
    gains = np.unique(np.round(np.array(gains), 12))
    return gains


@dataclass
class RobustStability:
    """Robust stability of a PID over the band.

    Attributes
    ----------
    stable : bool
        Every (tau, kappa) of the band gives a stable loop.
    gain_margin_up : float
        Smallest ``kappa_crit / hi(tau)`` over tau (kappa may grow by this factor).
    gain_margin_down : float
        Smallest ``lo(tau) / kappa_crit`` below the band (``inf``: stable down to 0).
    tau_at_up_ms : float
        Where the upward margin is smallest.
    worst_radius : float
        Largest closed-loop pole modulus on the checking grid.
    """

    stable: bool
    gain_margin_up: float
    gain_margin_down: float
    tau_at_up_ms: float
    worst_radius: float


def _band_ratio(pid, uset, tau_ms, ts_s, oa, dead_time_us=0.0):
    lo, hi = uset.kappa_limits(tau_ms)
    crit = critical_gains(pid, tau_ms, ts_s, oa, dead_time_us=dead_time_us)
    above = crit[crit > hi]
    below = crit[crit < lo]
    inside = crit[(crit >= lo) & (crit <= hi)]
    up = above.min() / hi if above.size else np.inf
    down = lo / below.max() if below.size else np.inf
    return up, down, inside.size


def robust_stability(
    pid: Pid,
    uset: UncertaintySet,
    n_tau: int = 400,
    ts_s: float = TS_S,
    oa_per_step: int = 3,
    dead_time_us: float = 0.0,
) -> RobustStability:
    """Exact robust stability over the band by critical gains per tau (see module doc),
    with the loop's dead time `dead_time_us` (a fractional delay)."""
    taus = np.geomspace(uset.tau_min_ms, uset.tau_max_ms, n_tau)
    ups, downs, inside = [], [], 0
    dt = dead_time_us
    for t in taus:
        u, d, n_in = _band_ratio(pid, uset, t, ts_s, oa_per_step, dt)
        ups.append(u)
        downs.append(d)
        inside += n_in
    ups, downs = np.array(ups), np.array(downs)
    i = int(np.argmin(ups))
    tau_up, up = float(taus[i]), float(ups[i])
    if np.isfinite(up):
        lo_t = np.log(taus[max(i - 1, 0)])
        hi_t = np.log(taus[min(i + 1, n_tau - 1)])
        if hi_t > lo_t:
            res = minimize_scalar(
                lambda v: _band_ratio(pid, uset, np.exp(v), ts_s, oa_per_step, dt)[0],
                bounds=(lo_t, hi_t),
                method="bounded",
                options={"xatol": 1e-9},
            )
            if res.fun < up:
                up, tau_up = float(res.fun), float(np.exp(res.x))
    # one stable point per tau (the band's middle) closes the argument
    fam = LoopFamily(taus, uset.kappa(taus, 0.5), ts_s=ts_s, oa_per_step=oa_per_step, dead_time_us=dt)
    rad_mid = fam.spectral_radius(pid)
    tg, kg = uset.grid(60, 9)
    rad = LoopFamily(tg, kg, ts_s=ts_s, oa_per_step=oa_per_step, dead_time_us=dt).spectral_radius(pid)
    stable = bool(inside == 0 and np.all(rad_mid < 1.0) and np.all(rad < 1.0))
    return RobustStability(stable, up, float(np.min(downs)), tau_up, float(max(rad.max(), rad_mid.max())))


@dataclass
class Margins:
    """Worst classical margins over a grid of the band, and where they occur.

    Attributes
    ----------
    gain_margin : float
        Smallest upward gain margin (factor), and ``at_gm`` its (tau, kappa).
    phase_margin_deg : float
    delay_margin_ms : float
        ``PM / w_c``: the smallest extra loop delay that destabilises, ms.
    ms : float
        Largest ``||S||_inf``; ``mks``: largest ``||K S||_inf`` (mW/degC).
    """

    gain_margin: float
    at_gm: tuple
    phase_margin_deg: float
    at_pm: tuple
    delay_margin_ms: float
    at_dm: tuple
    ms: float
    at_ms: tuple
    mks: float
    crossover_rad_s: tuple = field(default=(np.nan, np.nan))

    def to_dict(self):
        """Plain dict."""
        return asdict(self)


def loop_crossovers(
    pid: Pid,
    tau_ms: float,
    kappa: float,
    ts_s: float = TS_S,
    oa_per_step: int = 3,
    tol: float = 1e-6,
    dead_time_us: float = 0.0,
):
    """Gain-crossover frequencies and phase margins of ``L = G K``, exact.

    ``|L(e^{jw})| = 1`` iff ``|N|^2 = |D|^2`` on the unit circle, i.e. ``z`` is a
    unit-circle root of ``Q(z) = N(z) N_rev(z) - D(z) D_rev(z)`` (``N`` padded
    to the degree of ``D``; ``rev``: reversed coefficients).

    Returns
    -------
    w_rad_s : ndarray
        Crossover frequencies in (0, pi/Ts], rad/s.
    pm_deg : ndarray
        ``180 + arg L`` at each, wrapped to (-180, 180].
    """
    d, n = _loop_polynomials(pid, tau_ms, kappa, ts_s, oa_per_step, dead_time_us)
    n = np.r_[np.zeros(len(d) - len(n)), n]
    q = np.polysub(np.polymul(n, n[::-1]), np.polymul(d, d[::-1]))
    q = np.trim_zeros(q, "f")
    roots = np.roots(q) if q.size > 1 else np.array([])
    if dead_time_us == 0.0:  # the polynomial is well conditioned: its roots are exact
        roots = roots[(np.abs(np.abs(roots) - 1.0) < tol) & (np.imag(roots) >= -tol)]
        w = np.unique(np.round(np.abs(np.angle(roots)), 10))
    else:

        def gap(w):
            z = np.exp(1j * w)
            return float(abs(np.polyval(n, z)) ** 2 - abs(np.polyval(d, z)) ** 2)

        w = _zeros_on_circle(roots[np.imag(roots) >= -1e-2], gap)
    w = w[w > 0]
    z = np.exp(1j * w)
    lz = np.polyval(n, z) / np.polyval(d, z)
    pm = np.rad2deg(np.angle(-lz))
    return w / ts_s, pm


def margins(
    pid: Pid,
    uset: UncertaintySet,
    n_tau: int = 25,
    n_kappa: int = 5,
    ts_s: float = TS_S,
    oa_per_step: int = 3,
    dead_time_us: float = 0.0,
) -> Margins:
    """Gain, phase and delay margins and Ms over a (log tau x band offset) grid.

    The gain margin is the smallest factor by which kappa may grow before a
    critical gain (:func:`critical_gains`); the phase margin the smallest
    ``180 + arg L`` over the gain crossovers (:func:`loop_crossovers`); the
    delay margin the smallest extra loop delay ``PM / w_c`` that destabilises.
    All with the loop's dead time `dead_time_us` in the plant (a fractional
    delay): the delay margin is then what is left beyond it.
    """
    tau, kap = uset.grid(n_tau, n_kappa)
    gms, pms, dms, wcs = [], [], [], []
    crit_cache = {}
    dt = dead_time_us
    for t, k in zip(tau, kap):
        if t not in crit_cache:
            crit_cache[t] = critical_gains(pid, t, ts_s, oa_per_step, dead_time_us=dt)
        crit = crit_cache[t]
        up = crit[crit > k]
        gms.append(up.min() / k if up.size else np.inf)
        w_c, pm = loop_crossovers(pid, t, k, ts_s, oa_per_step, dead_time_us=dt)
        if w_c.size:
            j = int(np.argmin(pm))
            pms.append(pm[j])
            dms.append(np.min(np.deg2rad(np.mod(pm, 360.0)) / w_c) * 1e3)
            wcs.append(w_c[j])
        else:
            pms.append(np.inf)
            dms.append(np.inf)
            wcs.append(np.nan)
    gms, pms, dms, wcs = (np.array(v) for v in (gms, pms, dms, wcs))
    fam = LoopFamily(tau, kap, ts_s=ts_s, oa_per_step=oa_per_step, dead_time_us=dt)
    ms, mks = fam.sensitivity_peaks(pid)

    def at(arr, fn):
        i = int(fn(arr))
        return (float(tau[i]), float(kap[i]))

    return Margins(
        float(gms.min()),
        at(gms, np.argmin),
        float(pms.min()),
        at(pms, np.argmin),
        float(dms.min()),
        at(dms, np.argmin),
        float(ms.max()),
        at(ms, np.argmax),
        float(mks.max()),
        (float(np.nanmin(wcs)), float(np.nanmax(wcs))),
    )


def engine_config(pid: Pid, prefilter=None, base=None, anti_windup: str | None = None, copy: bool = True):
    """A ``retherm._core.EngineConfig`` running `pid` and `prefilter`.

    Parameters
    ----------
    pid : Pid
    prefilter : (num, den), optional
        Descending powers of z (default: the base config's).
    base : EngineConfig, optional
        Source of every other section (default ``EngineConfig.Paper()``).
    anti_windup : str, optional
        ``"integral_sum_correction"``, ``"back_calculation"`` or ``"none"``
        (default: the base config's).
    copy : bool
        Work on a copy of `base` (False: modify `base` in place, for speed).
    """
    import copy as copy_module

    import retherm._core as core

    cfg = base if base is not None else core.EngineConfig.Paper()
    if copy:
        cfg = copy_module.deepcopy(cfg)
    p = cfg.pid
    p.kp_mw_per_c, p.ti_s, p.td_s = pid.kp_mw_per_c, pid.ti_s, pid.td_s
    p.integrator = core.INTEGRATOR_FORM_NAMES[pid.integrator]  # the engine's own name tables
    p.derivative = core.DERIVATIVE_FORM_NAMES[pid.derivative]
    if anti_windup is not None:
        p.anti_windup = core.ANTI_WINDUP_NAMES[anti_windup]
    cfg.pid = p
    cfg.ts_s = pid.ts_s
    if prefilter is not None:
        pf = cfg.prefilter
        pf.num, pf.den = [float(v) for v in prefilter[0]], [float(v) for v in prefilter[1]]
        cfg.prefilter = pf
    cfg.Validate()
    return cfg


@dataclass
class TimeDomain:
    """Worst closed-loop shot figures over a grid of the band and aims.

    Attributes (``true_*``: the site temperature; others: the measured one)
    ----------
    worst_rise_ms, true_worst_rise_ms : float
        Largest rise time (``inf`` if a shot never reaches its aim), and
        ``at_rise``, ``true_at_rise``: (tau_ms, kappa, aim_c).
    worst_overshoot_pct, true_worst_overshoot_pct : float
        Largest M, and ``at_overshoot``, ``true_at_overshoot``.
    t_ratio_pct, true_t_ratio_pct : (float, float)
        T_ratio range.
    peak_power_mw : float
    faults : int
        Shots that ended in an engine fault.
    n_shots : int
    true_worst_t95_ms : float
        Largest time for the true temperature to first cover 95 % of the
        rise to the aim (finite where ``t_rise`` is not), and ``true_at_t95``.
    """

    worst_rise_ms: float
    at_rise: tuple
    worst_overshoot_pct: float
    at_overshoot: tuple
    t_ratio_pct: tuple
    true_worst_rise_ms: float
    true_at_rise: tuple
    true_worst_overshoot_pct: float
    true_at_overshoot: tuple
    true_t_ratio_pct: tuple
    peak_power_mw: float
    faults: int
    n_shots: int
    true_worst_t95_ms: float = float("nan")
    true_at_t95: tuple = ()

    def to_dict(self):
        """Plain dict."""
        return asdict(self)


def shot_grid(uset: UncertaintySet, n_tau: int = 41, n_kappa: int = 7, aims_c=(30.0, 35.0, 40.0, 45.0, 50.0)):
    """``(tau_ms, kappa, aim_c)`` arrays over the band x aims."""
    tau, kap = uset.grid(n_tau, n_kappa)
    aims = np.asarray(aims_c, dtype=float)
    return np.repeat(tau, aims.size), np.repeat(kap, aims.size), np.tile(aims, tau.size)


def simulated_metrics_table(cfg, tau_ms, kappa, aim_c, duration_ms: float = 200.0) -> np.ndarray:
    """Rows of ``core.SHOT_METRICS_COLUMNS`` for the given shots, simulated through the engine code (noise-free);
    the metrics of one measured trace are :func:`retherm.metrics.shot_metrics`."""
    import retherm._core as core

    return np.asarray(
        core.SimulateShotMetrics(
            cfg, list(map(float, tau_ms)), list(map(float, kappa)), list(map(float, aim_c)), float(duration_ms)
        )
    )


def summarise_metrics(m: np.ndarray, tau, kap, aim) -> TimeDomain:
    """Worst cases of a metrics table (see :func:`simulated_metrics_table`)."""

    def worst(col):
        v = np.where(np.isnan(m[:, col]), np.inf, m[:, col])
        i = int(np.argmax(v))
        return float(v[i]), (float(tau[i]), float(kap[i]), float(aim[i]))

    r, at_r = worst(0)
    o, at_o = worst(1)
    tr, at_tr = worst(5)
    to, at_to = worst(6)

    def rng(col):
        v = m[:, col][np.isfinite(m[:, col])]
        return (float(v.min()), float(v.max())) if v.size else (np.nan, np.nan)

    return TimeDomain(
        r,
        at_r,
        o,
        at_o,
        rng(2),
        tr,
        at_tr,
        to,
        at_to,
        rng(7),
        float(np.max(m[:, 3])),
        int(np.count_nonzero(m[:, 4])),
        int(m.shape[0]),
    )


def settle_times(cfg, tau_ms, kappa, aim_c, duration_ms: float = 200.0, fraction: float = 0.95) -> np.ndarray:
    """Time (ms from loop start) at which the true temperature first covers
    `fraction` of the rise from the start temperature to the aim (``inf``: never)."""
    import retherm._core as core

    if fraction == 0.95:  # computed by the batched C++ simulation
        rows = core.SimulateShotMetrics(
            cfg, list(map(float, tau_ms)), list(map(float, kappa)), list(map(float, aim_c)), duration_ms
        )
        return rows[:, list(core.SHOT_METRICS_COLUMNS).index("true_t95_ms")]
    start = cfg.calibration.start_temperature_c
    out = np.empty(len(tau_ms))
    for i, (t, k, a) in enumerate(zip(tau_ms, kappa, aim_c)):
        r = core.SimulateShot(
            cfg,
            core.ThermalSiteParams(float(t), float(k), start),
            core.OaProbeParams(),
            core.ShotRequest(i + 1, float(a), duration_ms),
            core.ShotSimulationOptions(),
        )
        tm, temp = np.asarray(r.t_ms), np.asarray(r.true_temperature_c)
        level = start + fraction * (a - start)
        hit = np.nonzero((temp >= level) & (tm >= 0))[0]
        out[i] = tm[hit[0]] if hit.size else np.inf
    return out


def time_domain(
    cfg,
    uset: UncertaintySet,
    n_tau: int = 41,
    n_kappa: int = 7,
    aims_c=(30.0, 35.0, 40.0, 45.0, 50.0),
    duration_ms: float = 200.0,
) -> TimeDomain:
    """Simulate shots through the engine over the band and aims; the worst cases."""
    tau, kap, aim = shot_grid(uset, n_tau, n_kappa, aims_c)
    td = summarise_metrics(simulated_metrics_table(cfg, tau, kap, aim, duration_ms), tau, kap, aim)
    t95 = settle_times(cfg, tau, kap, aim, duration_ms)
    i = int(np.argmax(t95))
    td.true_worst_t95_ms = float(t95[i])
    td.true_at_t95 = (float(tau[i]), float(kap[i]), float(aim[i]))
    return td
