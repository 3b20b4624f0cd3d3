"""The names of the config's enums come from C++ once (retherm._core.*_NAMES, Name()).

They are the tables the TOML loader and ToString() read (retherm/enum_names.h):
every enum member has exactly one name, Name() is the inverse of the table,
the loader accepts each name and ToToml() writes it back.
"""

from __future__ import annotations

import pytest
import retherm._core as core

TABLES = [
    (core.INTEGRATOR_FORM_NAMES, core.IntegratorForm, "integrator"),
    (core.DERIVATIVE_FORM_NAMES, core.DerivativeForm, "derivative"),
    (core.ANTI_WINDUP_NAMES, core.AntiWindup, "anti_windup"),
    (core.CONTROLLER_TYPE_NAMES, core.ControllerType, None),
    (core.CONTROLLER_USED_NAMES, core.ControllerUsed, None),
]


@pytest.mark.parametrize("table,enum,_key", TABLES, ids=[t[1].__name__ for t in TABLES])
def test_every_member_has_one_name_and_name_is_the_inverse(table, enum, _key):
    assert sorted(table.values(), key=int) == sorted(enum.__members__.values(), key=int)
    assert len(set(table.values())) == len(table)
    for name, value in table.items():
        assert core.Name(value) == name
        assert name == name.lower() and " " not in name


def test_the_tables_are_in_the_order_the_loader_lists_them():
    assert list(core.INTEGRATOR_FORM_NAMES) == ["trapezoidal", "forward_euler", "backward_euler"]
    assert list(core.ANTI_WINDUP_NAMES) == ["integral_sum_correction", "back_calculation", "none"]
    assert list(core.CONTROLLER_TYPE_NAMES) == ["pid", "model_based"]
    with pytest.raises(ValueError, match="must be one of trapezoidal, forward_euler, backward_euler"):
        cfg = core.ToToml(core.EngineConfig.Paper()).replace('integrator = "trapezoidal"', 'integrator = "tustin"')
        core.ParseEngineConfig(cfg)


@pytest.mark.parametrize("table,enum,key", [t for t in TABLES if t[2]], ids=[t[2] for t in TABLES if t[2]])
def test_the_loader_reads_every_name_and_to_toml_writes_it(table, enum, key):
    paper = core.ToToml(core.EngineConfig.Paper())
    current = core.Name(getattr(core.EngineConfig.Paper().pid, key))
    for name, value in table.items():
        text = paper.replace(f'{key} = "{current}"', f'{key} = "{name}"')
        if name == "back_calculation":
            text = text.replace(f'{key} = "{name}"', f'{key} = "{name}"\ntt_s = 0.002')
        cfg = core.ParseEngineConfig(text)
        assert getattr(cfg.pid, key) == value
        assert f'{key} = "{name}"' in core.ToToml(cfg)


def test_python_integrator_forms_are_the_engine_s():
    from retherm.synthesis.pid import INTEGRATOR_FORMS

    assert set(INTEGRATOR_FORMS) == set(core.INTEGRATOR_FORM_NAMES)
