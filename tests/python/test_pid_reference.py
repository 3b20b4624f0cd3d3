"""The C++ PID (through the bindings) equals an independent Python reference
of its difference equations, step by step, for every form and anti-windup."""

from __future__ import annotations

import math

import numpy as np
import pytest
import retherm as rt


def reference_pid(errors, kp, ti, td, ts, form, aw, u_min, u_max, tt=1.0):
    """u = Kp (1 + I(z) + (Td/Ts)(z-1)/z) e, clamp to [u_min, u_max]."""
    e_prev, i, bc = 0.0, 0.0, 0.0
    out = []
    for e in errors:
        if form == rt.IntegratorForm.kTrapezoidal:
            di = kp * ts / ti * 0.5 * (e + e_prev)
        elif form == rt.IntegratorForm.kForwardEuler:
            di = kp * ts / ti * e_prev
        else:
            di = kp * ts / ti * e
        p = kp * e
        i = i + di + bc
        if aw == rt.AntiWindup.kIntegralSumCorrection:
            if p + i > u_max:
                i = u_max - p
            if p + i < u_min:
                i = u_min - p
        d = kp * td / ts * (e - e_prev)
        v = p + i + d
        u = min(max(v, u_min), u_max)
        bc = ts / tt * (u - v) if aw == rt.AntiWindup.kBackCalculation else 0.0
        out.append((p, i, d, v, u))
        e_prev = e
    return np.array(out)


# Every form and anti-windup the engine has, by its config name (the engine's own tables).
FORMS = dict(rt.INTEGRATOR_FORM_NAMES)
AW = dict(rt.ANTI_WINDUP_NAMES)


@pytest.mark.parametrize("form", list(FORMS))
@pytest.mark.parametrize("aw", list(AW))
def test_cpp_pid_equals_python_reference(form, aw):
    rng = np.random.default_rng(7)
    # A sequence that saturates both ways: large positive errors, then negative.
    errors = np.concatenate([rng.normal(30, 10, 60), rng.normal(-20, 10, 60), rng.normal(0, 3, 80)])
    cfg = rt.PidConfig()
    cfg.kp_mw_per_c, cfg.ti_s, cfg.td_s, cfg.ts_s = 2.0673, 9.1690e-5 * 60, -8.3629e-6 * 60, 1e-3
    cfg.integrator, cfg.anti_windup = FORMS[form], AW[aw]
    cfg.tt_s = 2e-3
    cfg.u_min_mw, cfg.u_max_mw = 0.0, 120.0
    pid = rt.Pid(cfg)
    got = np.array([[o.p_mw, o.i_mw, o.d_mw, o.unclamped_mw, o.u_mw] for o in (pid.Step(e) for e in errors)])
    want = reference_pid(
        errors, cfg.kp_mw_per_c, cfg.ti_s, cfg.td_s, cfg.ts_s, FORMS[form], AW[aw], 0.0, 120.0, cfg.tt_s
    )
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    assert got[:, 4].max() <= 120.0 and got[:, 4].min() >= 0.0
    # The sequence really exercised the limits (without anti-windup the
    # integral winds up and the lower one is never reached).
    assert (got[:, 3] > 120.0).any()
    assert AW[aw] == rt.AntiWindup.kNone or (got[:, 3] < 0.0).any()


def test_trapezoidal_derivative_form_matches_the_transfer_function():
    """The impulse response of the linear PID is that of
    Kp (1 + (Ts/Ti)(z+1)/(2(z-1)) + (Td/Ts)(z-1)/z)."""
    import control

    kp, ti, td, ts = 2.0673, 5.5014e-3, -5.01774e-4, 1e-3
    cfg = rt.PidConfig()
    cfg.kp_mw_per_c, cfg.ti_s, cfg.td_s, cfg.ts_s = kp, ti, td, ts
    cfg.anti_windup = rt.AntiWindup.kNone
    cfg.u_min_mw, cfg.u_max_mw = -1e4, 1e4
    pid = rt.Pid(cfg)
    n = 20
    impulse = np.zeros(n)
    impulse[0] = 1.0
    got = np.array([pid.Step(e).u_mw for e in impulse])
    z = control.TransferFunction.z
    c = kp * (1 + (ts / ti) * (z + 1) / (2 * (z - 1)) + (td / ts) * (z - 1) / z)
    c = control.tf(c.num[0][0], c.den[0][0], ts)
    resp = control.forced_response(c, T=np.arange(n) * ts, U=impulse)
    np.testing.assert_allclose(got, np.squeeze(resp.outputs), rtol=1e-9, atol=1e-9)


def test_bad_pid_config_names_the_field():
    cfg = rt.PidConfig()
    cfg.kp_mw_per_c, cfg.ti_s = 1.0, -1.0
    with pytest.raises(ValueError, match=r"pid\.ti_s = -1 is invalid"):
        rt.Pid(cfg)
    cfg.ti_s, cfg.td_s = 1.0, math.nan
    with pytest.raises(ValueError, match=r"pid\.td_s"):
        cfg.Validate()
