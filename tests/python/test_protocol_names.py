"""One source of truth for the protocol's names: the Python tables come from
the generated messages, and they agree with the core's enums as bound in
retherm._core (the C++ side is held to the messages by static_asserts in
cpp/apps/protocol_checks.h)."""

from __future__ import annotations

import re

import retherm._core as core
from retherm.transport import CONTROLLER_NAMES, FAULT_NAMES, STATE_NAMES


def snake(camel: str) -> str:
    """kOaTimeout -> oa_timeout"""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", camel[1:]).lower()


def test_every_core_fault_has_the_message_constant_of_its_name():
    members = core.Fault.__members__
    assert {int(v): snake(k) for k, v in members.items()} == FAULT_NAMES


def test_every_core_state_has_the_message_constant_of_its_name():
    members = core.EngineState.__members__
    assert {int(v): snake(k).upper() for k, v in members.items()} == STATE_NAMES


def test_controller_names_cover_every_value():
    assert sorted(CONTROLLER_NAMES) == [0, 1, 2, 3]
    assert CONTROLLER_NAMES[0] == "pid"
    # The message's names are the core's (kControllerUsedNames), value for value.
    assert {int(v): name for name, v in core.CONTROLLER_USED_NAMES.items()} == CONTROLLER_NAMES


def test_the_python_channel_names_are_the_engines():
    """cpp/apps/channels.h names every channel the engine and the plant use; transport.py the same."""
    from pathlib import Path

    from retherm import transport

    header = (Path(__file__).resolve().parents[2] / "cpp" / "apps" / "channels.h").read_text()
    cpp = dict(re.findall(r'k(\w+)Channel = "(RETHERM_\w+)"', header))
    assert len(cpp) == 10, cpp
    for camel, name in cpp.items():
        assert getattr(transport, snake("k" + camel).upper()) == name, camel


def test_readiness_names_are_the_cores():
    from retherm.transport import READINESS_NAMES

    assert {int(v): snake(k).upper() for k, v in core.Readiness.__members__.items()} == READINESS_NAMES
