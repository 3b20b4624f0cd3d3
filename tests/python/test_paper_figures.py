"""The paper's figures have one owner, retherm.paper: the C++ engine's EngineConfig::Paper(), the shipped
config/paper_pid.toml and the synthesis' defaults are pinned to it, so that a figure changed in one place and
not the others fails here."""

from __future__ import annotations

import pytest
from conftest import REPO
from retherm import _core, paper
from retherm.synthesis import PAPER_PID, UncertaintySet, Weights
from retherm.synthesis.timedesign import PAPER_PREFILTER


@pytest.mark.parametrize(
    "cfg",
    [_core.EngineConfig.Paper(), _core.LoadEngineConfigFile(str(REPO / "config" / "paper_pid.toml"))],
    ids=["EngineConfig::Paper()", "config/paper_pid.toml"],
)
def test_the_engines_paper_config_is_the_papers(cfg):
    assert cfg.ts_s == paper.TS_S
    assert cfg.pid.kp_mw_per_c == paper.PID_KP_MW_PER_C
    assert cfg.pid.ti_s == pytest.approx(paper.PID_TI_MIN * 60.0, rel=1e-15)
    assert cfg.pid.td_s == pytest.approx(paper.PID_TD_MIN * 60.0, rel=1e-15)
    assert tuple(cfg.prefilter.num) == paper.PREFILTER_NUM
    assert tuple(cfg.prefilter.den) == paper.PREFILTER_DEN
    assert cfg.limits.power_max_mw == paper.POWER_MAX_MW


def test_the_synthesis_defaults_are_the_papers():
    w = Weights()
    assert (w.ws_num, w.ws_den, w.wk_num, w.wk_den) == (paper.WS_NUM, paper.WS_DEN, paper.WK_NUM, paper.WK_DEN)
    assert (
        (w.wr_num, w.wr_den) == (paper.PREFILTER_NUM, paper.PREFILTER_DEN) == (PAPER_PREFILTER.num, PAPER_PREFILTER.den)
    )
    assert w.ts_s == paper.TS_S
    assert PAPER_PID.kp_mw_per_c == paper.PID_KP_MW_PER_C
    assert PAPER_PID.ti_s == paper.PID_TI_MIN * 60.0 and PAPER_PID.td_s == paper.PID_TD_MIN * 60.0
    band = UncertaintySet.paper()
    assert (band.tau_min_ms, band.tau_max_ms) == paper.TAU_BAND_MS
    assert (band.kappa_min, band.kappa_max) == paper.KAPPA_BAND_C_PER_MW
    c = paper.CORRELATION
    assert (band.slope_per_s, band.intercept, band.band) == (
        c["slope_c_per_mw_s"],
        c["intercept_c_per_mw"],
        c["band_c_per_mw"],
    )
