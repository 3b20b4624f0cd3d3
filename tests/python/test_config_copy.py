"""EngineConfig and its sections copy from Python: copy.copy and copy.deepcopy give independent objects.

A config read through a section (``cfg.pid``) is a view into the C++ struct:
changing a copy must never change the original, nor the other way round, at
any depth (PID gains, prefilter coefficients, calibration model, provenance).
"""

from __future__ import annotations

import copy

import pytest
import retherm._core as core

COPIES = [copy.copy, copy.deepcopy]


def paper_with_provenance() -> core.EngineConfig:
    cfg = core.EngineConfig.Paper()
    cfg.source = "paper"
    cfg.provenance = '[provenance]\ntool = "test"\n'
    return cfg


@pytest.mark.parametrize("copier", COPIES, ids=lambda f: f.__name__)
def test_a_copy_equals_the_original(copier):
    cfg = paper_with_provenance()
    c = copier(cfg)
    assert c is not cfg
    assert isinstance(c, core.EngineConfig)
    assert core.ToToml(c) == core.ToToml(cfg)
    assert c.source == "paper"


@pytest.mark.parametrize("copier", COPIES, ids=lambda f: f.__name__)
def test_changing_the_copy_leaves_the_original(copier):
    cfg = paper_with_provenance()
    before = core.ToToml(cfg)
    c = copier(cfg)
    c.ts_s = 5e-4
    c.pid.kp_mw_per_c = 1.5
    c.pid.integrator = core.IntegratorForm.kBackwardEuler
    pf = c.prefilter
    pf.num = [0.1, 0.2]
    c.prefilter = pf
    c.calibration.grueneisen.offset = 0.01
    c.limits.power_max_mw = 99.0
    c.model_based.n_tau = 7
    c.controller_type = core.ControllerType.kModelBased
    c.provenance = ""
    assert core.ToToml(cfg) == before
    assert cfg.pid.kp_mw_per_c == 2.0673
    assert cfg.pid.integrator == core.IntegratorForm.kTrapezoidal
    assert cfg.calibration.grueneisen.offset == 0.0043
    assert cfg.model_based.n_tau != 7
    assert cfg.controller_type == core.ControllerType.kPid


@pytest.mark.parametrize("copier", COPIES, ids=lambda f: f.__name__)
def test_changing_the_original_leaves_the_copy(copier):
    cfg = paper_with_provenance()
    c = copier(cfg)
    kept = core.ToToml(c)
    cfg.pid.ti_s = 0.01
    cfg.supervisor.oa_timeout_ms = 3.0
    assert core.ToToml(c) == kept


def test_a_copy_of_a_section_is_independent_of_its_config():
    cfg = core.EngineConfig.Paper()
    pid = copy.copy(cfg.pid)  # cfg.pid itself is a view into cfg
    pid.kp_mw_per_c = 3.0
    assert cfg.pid.kp_mw_per_c == 2.0673
    view = cfg.pid
    view.kp_mw_per_c = 3.0
    assert cfg.pid.kp_mw_per_c == 3.0  # the view, unlike the copy, writes through


def test_deepcopy_inside_a_container_keeps_shared_objects_shared():
    cfg = core.EngineConfig.Paper()
    both = copy.deepcopy({"a": cfg, "b": cfg})
    assert both["a"] is both["b"]  # deepcopy's memo: one copy for the one original
    both["a"].pid.kp_mw_per_c = 1.0
    assert cfg.pid.kp_mw_per_c == 2.0673


@pytest.mark.parametrize(
    "section",
    ["pid", "model_based", "prefilter", "limits", "calibration", "supervisor", "aom"],
)
@pytest.mark.parametrize("copier", COPIES, ids=lambda f: f.__name__)
def test_every_section_copies(section, copier):
    cfg = core.EngineConfig.Paper()
    original = getattr(cfg, section)
    c = copier(original)
    assert type(c) is type(original)
    assert c is not original


def test_a_copy_still_validates_and_runs_an_engine():
    c = copy.deepcopy(core.EngineConfig.Paper())
    c.Validate()
    engine = core.Engine(c)
    assert engine.state() == core.EngineState.kIdle
