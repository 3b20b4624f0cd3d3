"""The engine's live telemetry over LCM (engine_telemetry_t on RETHERM_ENGINE_TELEMETRY): the real
engine and plant processes, a shot, and what a listener hears of it while it runs.

The rows of a shot's telemetry are its result's trace, value for value, in consecutive batches from
row 0, all of them before the result; they arrive while the shot runs (not only at its end). The
figures of the run (batches, rows per batch, how old the newest row is when its batch arrives) are
logged, not judged: they depend on this shared VM.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest
from retherm.aom_command_t import aom_command_t
from retherm.processes import ProcessGroup
from retherm.recorder import TrafficRecorder
from retherm.transport import EngineClient
from witnessed import shot

pytestmark = pytest.mark.lcm
log = logging.getLogger(__name__)

COLUMNS = ("t_ms", "temperature_c", "reference_c", "power_mw", "state")


def rows_of(telemetry, shot_id):
    """The shot's telemetry batches (arrival s, message), checked consecutive from row 0, and its rows joined."""
    batches = [(t, m) for t, m in telemetry if m.shot_id == shot_id]
    rows = {c: [] for c in COLUMNS}
    for _, m in batches:
        assert m.first_index == len(rows["t_ms"]), "a gap or an overlap in the shot's rows"
        assert m.n == len(m.t_ms) == len(m.state)
        for c in COLUMNS:
            rows[c].extend(getattr(m, c))
    return batches, rows


def test_the_telemetry_of_a_shot_is_its_results_trace_and_arrives_while_it_runs(
    build_dir, lcm_url, tmp_path, config, witness
):
    with ProcessGroup(tmp_path) as group, TrafficRecorder(lcm_url) as rec:
        group.start_engine(config, lcm_url, extra=["--status-hz", "50"])
        group.start_plant(20.0, 0.553, lcm_url)
        client = EngineClient(lcm_url)
        status = client.wait_for_status(5.0)
        time.sleep(0.2)
        out = shot(witness, client, 40.0, 300.0)
        client.spin(0.1)  # anything after the result would show here
        heard = rec.snapshot()
    assert out.outcome == "DONE", out.reason

    batches, rows = rows_of(heard.telemetry, out.shot_id)
    result = next(m for m in heard.results if m.shot_id == out.shot_id)
    assert result.n >= 300
    for c in COLUMNS:  # float32 on both sides: exactly equal (NaN where the calibration measured nothing)
        got = np.asarray(rows[c], dtype=np.float32 if c != "state" else np.int8)
        want = np.asarray(getattr(result, c), dtype=got.dtype)
        assert np.array_equal(got, want, equal_nan=c != "state"), c
    assert rows["state"][0] == aom_command_t.STATE_CALIBRATING and rows["t_ms"][0] < 0  # the final times
    assert all(m.source_id == status.source_id for _, m in batches)
    assert all(m.dropped == 0 for _, m in batches)

    # live: batches all through the shot (300 ms at ~50 Hz), the first long before the result, none after it
    arrived = next(t for t, sid in heard.result_arrivals if sid == out.shot_id)
    assert len(batches) >= 5, len(batches)
    assert arrived - batches[0][0] > 0.15, "the telemetry came only at the end of the shot"
    assert batches[-1][0] <= arrived

    # the figures of this run: how old the newest row of a batch is when the batch arrives (a row's step
    # taken as the shot's end, the result's utime, less the rows after it at 1 ms each)
    ages_ms = [t * 1e3 - (result.utime * 1e-3 - (result.t_ms[-1] - m.t_ms[-1])) for t, m in batches]
    sizes = [len(m.encode()) for _, m in batches]
    gaps_ms = np.diff([t for t, _ in batches]) * 1e3
    log.info(
        "telemetry of a 300 ms shot: %d batches, %d rows (%.0f per batch), every %.1f ms (median), %d-%d bytes;"
        " newest row's age at arrival p50 %.1f ms, max %.1f ms",
        len(batches),
        len(rows["t_ms"]),
        np.median([m.n for _, m in batches]),
        np.median(gaps_ms),
        min(sizes),
        max(sizes),
        np.median(ages_ms),
        max(ages_ms),
    )
