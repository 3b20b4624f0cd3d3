"""Shot requests out of range in any field, including a start temperature of
+-inf, are REJECTED over LCM with a reason naming the field, and the laser
stays off."""

from __future__ import annotations

import math
import time

import pytest
from retherm.aom_command_t import aom_command_t
from retherm.processes import ProcessGroup
from retherm.shot_result_t import shot_result_t
from retherm.transport import EngineClient

pytestmark = pytest.mark.lcm

INF = math.inf
BAD = [  # (aim, duration, max irradiation, start temperature) -> field named
    ((40.0, 100.0, 0.0, INF), "shot.start_temperature_c"),
    ((40.0, 100.0, 0.0, -INF), "shot.start_temperature_c"),
    ((40.0, 100.0, 0.0, 50.0), "shot.start_temperature_c"),
    ((40.0, 100.0, 0.0, -3.0), "shot.start_temperature_c"),
    ((math.nan, 100.0, 0.0, 0.0), "shot.aim_c"),
    ((INF, 100.0, 0.0, 0.0), "shot.aim_c"),
    ((75.0, 100.0, 0.0, 0.0), "shot.aim_c"),
    ((40.0, INF, 0.0, 0.0), "shot.duration_ms"),
    ((40.0, -5.0, 0.0, 0.0), "shot.duration_ms"),
    ((40.0, 100.0, INF, 0.0), "shot.max_irradiation_ms"),
    ((40.0, 100.0, math.nan, 0.0), "shot.max_irradiation_ms"),
    ((40.0, 100.0, 50.0, 0.0), "shot.duration_ms"),
]


def test_out_of_range_requests_are_rejected_by_field_and_the_laser_stays_off(build_dir, lcm_url, tmp_path, config):
    with ProcessGroup(tmp_path) as group:
        group.start_engine(config, lcm_url, extra=["--status-hz", "50"])
        group.start_plant(20.0, 0.553, lcm_url)
        client = EngineClient(lcm_url)
        client.wait_for_status(5.0)
        time.sleep(0.1)
        answers = []
        for (aim, dur, cap, t0), field in BAD:
            t = time.monotonic()
            sid = client.request_shot(aim, dur, cap, t0)
            m = client.wait_result(sid, 2.0)
            answers.append((m, field, time.monotonic() - t))
        client.spin(0.1)
        status = client.status
        group.close()
    for m, field, _ in answers:
        assert m is not None, field
        assert m.outcome == shot_result_t.OUTCOME_REJECTED, (field, m.reason)
        assert field in m.reason, (field, m.reason)
    assert client.max_power_by_source[status.source_id] == 0.0
    assert status.state == aom_command_t.STATE_IDLE  # nothing started
