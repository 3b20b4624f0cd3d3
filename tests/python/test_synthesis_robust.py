"""Robust synthesis: gamma no higher than the paper's PID, robust stability over the band."""

import numpy as np
import pytest
from retherm.synthesis import PAPER_PID, LoopFamily, UncertaintySet, hinfnorm_slicot, robust_synthesis, worst_case
from retherm.synthesis.optimize import minimise_peak, random_starts
from retherm.synthesis.pid import Pid
from retherm.synthesis.verify import critical_gains, loop_crossovers, margins, robust_stability


@pytest.fixture(scope="module")
def design():
    uset = UncertaintySet.paper()
    return uset, robust_synthesis(uset, Pid(1.0, 0.01, 0.0), n_starts=3, seed=1)


def test_synthesised_gamma_not_above_the_papers(design):
    uset, res = design
    paper = worst_case(PAPER_PID, uset)
    mine = worst_case(res.pid, uset)
    # exact check at the worst plants found
    g_mine = hinfnorm_slicot(LoopFamily([mine.tau_ms], [mine.kappa]).state_space(0, res.pid))[0]
    g_paper = hinfnorm_slicot(LoopFamily([paper.tau_ms], [paper.kappa]).state_space(0, PAPER_PID))[0]
    assert g_mine <= g_paper
    # the robust loop's stopping rule: no plant of the set beyond gamma by more than 1 %
    assert mine.gamma <= res.gamma * 1.01
    # and a dense grid of the batched evaluation agrees
    fam = LoopFamily(*uset.grid(50, 11, log_tau=False))
    assert np.max(fam.norms(res.pid)[0]) <= mine.gamma * (1 + 1e-9)
    # and so does SLICOT, independently of the batched code, on a coarse grid
    taus, kappas = uset.grid(6, 3, log_tau=False)
    coarse = LoopFamily(taus, kappas)
    g_slicot = [hinfnorm_slicot(coarse.state_space(i, res.pid))[0] for i in range(len(taus))]
    assert max(g_slicot) <= mine.gamma * (1 + 1e-6)


def test_synthesised_pid_is_robustly_stable(design):
    uset, res = design
    rs = robust_stability(res.pid, uset)
    assert rs.stable and rs.gain_margin_up > 1.0 and rs.worst_radius < 1.0


def test_minimax_from_random_starts_is_reproducible():
    uset = UncertaintySet.paper()
    fam = LoopFamily(*uset.corners())
    starts = random_starts(3, np.random.default_rng(7), Pid(1.0, 0.01, 0.0), fam)
    res = minimise_peak(fam, starts)
    gammas = sorted(g for _, g in res.starts)
    # at least two starts reach the same optimum
    assert gammas[1] == pytest.approx(gammas[0], rel=1e-4)
    assert res.gamma == pytest.approx(gammas[0])


def test_critical_gains_are_where_poles_cross_the_unit_circle():
    for pid in (PAPER_PID, Pid(1.74, 13.6e-3, -0.5e-3)):
        for tau in (7.27, 20.0, 77.65):
            crit = critical_gains(pid, tau)
            assert crit.size >= 1
            for k in crit:
                fam = LoopFamily([tau, tau], [k * (1 - 1e-6), k * (1 + 1e-6)])
                r = fam.spectral_radius(pid)
                assert r[0] == pytest.approx(1.0, abs=1e-5) and r[1] == pytest.approx(1.0, abs=1e-5)
            # below the first critical gain the loop is stable, above it not
            fam = LoopFamily([tau, tau], [crit[0] * 0.99, crit[0] * 1.01])
            r = fam.spectral_radius(pid)
            assert r[0] < 1.0 < r[1]


def test_paper_pid_margins_match_the_independent_reproduction():
    uset = UncertaintySet.paper()
    rs = robust_stability(PAPER_PID, uset)
    assert rs.stable
    assert rs.gain_margin_up == pytest.approx(7.44, abs=0.01)
    mg = margins(PAPER_PID, uset)
    assert mg.phase_margin_deg == pytest.approx(29.7, abs=0.05)
    assert mg.ms == pytest.approx(1.98, abs=0.005)


def test_crossovers_match_python_control():
    import warnings

    import control
    from retherm.synthesis import plant_tf

    for pid in (PAPER_PID, Pid(1.74, 13.6e-3, -0.5e-3)):
        for tau, kap in ((7.27, 0.33), (77.65, 1.5057), (20.0, 0.7)):
            w, pm = loop_crossovers(pid, tau, kap)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _, pm_ref, _, _, wgc_ref, _ = control.stability_margins(plant_tf(tau, kap) * pid.to_control())
            assert np.min(pm) == pytest.approx(pm_ref, abs=1e-5)
            assert w[np.argmin(pm)] == pytest.approx(wgc_ref, rel=1e-6)


def test_robust_loop_from_the_nominal_plant_adds_the_worst_plants():
    uset = UncertaintySet.paper()
    res = robust_synthesis(uset, Pid(1.0, 0.01, 0.0), n_starts=2, seed=1, initial="nominal")
    assert res.iterations >= 2
    assert res.scenarios[0].size == res.iterations
    # each round but the last found a plant beyond its gamma; the last none beyond 1 %
    for h in res.history[:-1]:
        assert h["worst_gamma"] > h["gamma"] * 1.01
    assert res.history[-1]["worst_gamma"] <= res.history[-1]["gamma"] * 1.01
    assert res.worst.gamma < worst_case(PAPER_PID, uset).gamma
