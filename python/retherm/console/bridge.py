"""The console's side of the transport: an :class:`~retherm.transport.EngineClient`
in a thread of its own, which hears the engine (status, shot results, the
running shot's telemetry, a campaign's progress) and sends the operator's
requests (shot, ABORT, RESET) with the client's own semantics: the engine
validates every request and answers a refused shot with its reason.

Everything LCM happens in that thread: what the web server asks is queued to
it (sent within ~10 ms), and what it hears is handed to a callback as small
events, decoded and made JSON-ready in the thread (the server's event loop
only files them).
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from retherm.campaign_progress_t import campaign_progress_t
from retherm.console.requests import ShotForm
from retherm.console.shots import ShotRow
from retherm.engine_status_t import engine_status_t
from retherm.engine_telemetry_t import engine_telemetry_t
from retherm.shot_result_t import shot_result_t
from retherm.transport import (
    CAMPAIGN_PROGRESS,
    ENGINE_STATUS,
    ENGINE_TELEMETRY,
    SHOT_RESULT,
    EngineClient,
    ShotOutcome,
    check_lcm_url,
    decode_exactly,
)

log = logging.getLogger(__name__)


def json_floats(values) -> list:
    """Floats for JSON (which has no NaN): NaN and inf become None."""
    return [float(v) if math.isfinite(v) else None for v in values]


@dataclass(frozen=True)
class StatusEvent:
    """An engine status, when it arrived (time.monotonic, s) and the last AOM command heard then."""

    status: engine_status_t
    arrival_s: float
    laser_mw: float | None
    laser_state: int | None


@dataclass(frozen=True)
class TelemetryEvent:
    """A batch of the running shot's trace rows (JSON-ready lists)."""

    shot_id: int
    first_index: int
    t_ms: list
    temperature_c: list
    reference_c: list
    power_mw: list
    state: list
    dropped: int
    dose: list


@dataclass(frozen=True)
class ResultEvent:
    """A shot's result as a row of the console's table."""

    row: ShotRow


@dataclass(frozen=True)
class ProgressEvent:
    """A campaign's progress."""

    progress: campaign_progress_t


class LcmBridge:
    """Hears the engine on `url` and talks to it, in a thread of its own.

    Parameters
    ----------
    url : str
        The LCM URL (the project's policy: udpm on 239.255.x.y with ttl=0).
    """

    def __init__(self, url: str):
        self.url = check_lcm_url(url)
        self._client = EngineClient(self.url)
        lc = self._client.lc
        lc.subscribe(ENGINE_STATUS, self._on_status)
        lc.subscribe(SHOT_RESULT, self._on_result)
        lc.subscribe(ENGINE_TELEMETRY, self._on_telemetry)
        lc.subscribe(CAMPAIGN_PROGRESS, self._on_progress)
        self.undecodable = 0
        self._deliver: Callable[[object], None] | None = None
        self._outgoing: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # The web server's side.

    def start(self, deliver: Callable[[object], None]) -> None:
        """Start the thread; `deliver(event)` is called in it for every event."""
        if self._thread is not None:
            raise RuntimeError("the bridge is already started")
        self._deliver = deliver
        self._thread = threading.Thread(target=self._run, name="console-lcm", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout_s)

    def request_shot(self, form: ShotForm, shot_id: int) -> None:
        """Send a shot request (EngineClient.request_shot); its result comes as a ResultEvent."""
        self._outgoing.put(
            lambda: self._client.request_shot(
                form.aim_c, form.duration_ms, form.max_irradiation_ms, shot_id=shot_id, dose_target=form.dose_target
            )
        )

    def abort(self) -> None:
        self._outgoing.put(self._client.abort)

    def reset(self) -> None:
        self._outgoing.put(self._client.reset)

    # The thread.

    def _run(self) -> None:
        lc = self._client.lc
        while not self._stop.is_set():
            try:
                lc.handle_timeout(10)
                while True:
                    try:
                        send = self._outgoing.get_nowait()
                    except queue.Empty:
                        break
                    send()
            except Exception:  # noqa: BLE001 - the thread must outlive one bad message or send
                log.exception("console: LCM bridge")
                time.sleep(0.01)

    def _emit(self, event) -> None:
        try:
            self._deliver(event)
        except RuntimeError:  # the server's event loop is closed: we are shutting down
            self._stop.set()

    def _decode(self, cls, data):
        m = decode_exactly(cls, data)
        if m is None:
            self.undecodable += 1
        return m

    def _on_status(self, _channel, data) -> None:
        m = self._decode(engine_status_t, data)
        if m is None:
            return
        aom = self._client.last_aom
        self._emit(
            StatusEvent(
                m,
                time.monotonic(),
                aom.power_mw if aom is not None else None,
                aom.state if aom is not None else None,
            )
        )

    def _on_result(self, _channel, data) -> None:
        m = self._decode(shot_result_t, data)
        if m is None:
            return
        self._client.forget(m.shot_id)  # every result is ours to keep, in the table
        self._emit(ResultEvent(ShotRow.from_outcome(ShotOutcome.from_message(m))))

    def _on_telemetry(self, _channel, data) -> None:
        m = self._decode(engine_telemetry_t, data)
        if m is None:
            return
        self._emit(
            TelemetryEvent(
                m.shot_id,
                m.first_index,
                json_floats(m.t_ms),
                json_floats(m.temperature_c),
                json_floats(m.reference_c),
                json_floats(m.power_mw),
                list(m.state),
                m.dropped,
                json_floats(m.omega),
            )
        )

    def _on_progress(self, _channel, data) -> None:
        m = self._decode(campaign_progress_t, data)
        if m is not None:
            self._emit(ProgressEvent(m))
