"""What the console knows of the engine, and the messages the page receives.

Pure logic on the bridge's events (retherm.console.bridge): no thread, no
socket, no clock of its own (the caller passes ``now``). The engine counts as
connected only while its status keeps arriving: :meth:`ConsoleState.check_link`
declares it lost once no status came for `lost_after_s`, and from then on the
page is sent no state of the engine but "lost" (never a stale "ready").

Messages (JSON objects with a ``type``): ``snapshot`` (everything, to a page
that connects), ``status``, ``link``, ``telemetry``, ``result``, ``progress``.
"""

from __future__ import annotations

from dataclasses import dataclass

from retherm.console.bridge import ProgressEvent, ResultEvent, StatusEvent, TelemetryEvent, json_floats
from retherm.console.requests import SHOT_FIELDS
from retherm.console.shots import ShotTable, finite_or_none
from retherm.transport import STATE_NAMES, status_dict

#: trace columns of the live shot, as the telemetry and the page name them
LIVE_COLUMNS = ("t_ms", "temperature_c", "reference_c", "power_mw", "state", "dose")


@dataclass
class Link:
    """Whether the engine's status arrives: the last arrival (time.monotonic, s)."""

    connected: bool = False
    last_status_s: float | None = None
    ever: bool = False  # a status was ever heard

    def as_json(self, now: float, lost_after_s: float) -> dict:
        age = None if self.last_status_s is None else max(0.0, now - self.last_status_s)
        if self.connected:
            why = ""
        elif not self.ever:
            why = "no engine status heard yet"
        else:
            why = f"no engine status for {age:.1f} s (limit {lost_after_s:g} s)"
        return {"connected": self.connected, "status_age_s": age, "reason": why}


def status_json(ev: StatusEvent, oa_rate_hz: float | None) -> dict:
    """The engine's status as the page shows it (transport.status_dict; JSON has no NaN: null)."""
    out = {k: finite_or_none(v) if isinstance(v, float) else v for k, v in status_dict(ev.status).items()}
    del out["utime"]  # the engine's clock: the page times the status by its arrival
    out["oa_rate_hz"] = oa_rate_hz
    out["laser_mw"] = finite_or_none(ev.laser_mw) if ev.laser_mw is not None else None
    out["laser_state"] = STATE_NAMES.get(ev.laser_state, str(ev.laser_state)) if ev.laser_state is not None else None
    return out


def progress_json(ev: ProgressEvent) -> dict:
    p = ev.progress
    return {
        "label": p.label,
        "config": p.config,
        "shots_done": p.shots_done,
        "shots_total": p.shots_total,
        "site": p.site,
        "site_index": p.site_index,
        "aim_c": finite_or_none(p.aim_c),
        "faults": p.faults,
        "repeats": p.repeats,
        "finished": bool(p.finished),
    }


class ConsoleState:
    """The engine as last heard, the shot table, the live shot and a campaign's progress.

    Parameters
    ----------
    lost_after_s : float
        The engine is lost after this long without a status (its period is
        1 / --status-hz of the engine: 0.1 s by default).
    """

    def __init__(self, lost_after_s: float = 0.5, table_capacity: int = 1000):
        if not lost_after_s > 0:
            raise ValueError(f"lost_after_s = {lost_after_s} must be > 0")
        self.lost_after_s = lost_after_s
        self.link = Link()
        self.status: dict | None = None
        self.shots = ShotTable(table_capacity)
        self.live: dict | None = None
        self.progress: dict | None = None
        self.telemetry_dropped = 0
        self._last_oa: tuple[int, int] | None = None  # (engine utime us, oa_samples) of the last status

    def handle(self, event, now: float) -> list[dict]:
        """File one bridge event; the messages for the page."""
        if isinstance(event, StatusEvent):
            return self._on_status(event, now)
        if isinstance(event, TelemetryEvent):
            return self._on_telemetry(event)
        if isinstance(event, ResultEvent):
            return self._on_result(event)
        if isinstance(event, ProgressEvent):
            self.progress = progress_json(event)
            return [{"type": "progress", "progress": self.progress}]
        raise TypeError(f"not a bridge event: {event!r}")

    def check_link(self, now: float) -> list[dict]:
        """The engine is lost once no status came for lost_after_s: a ``link`` message then."""
        link = self.link
        if link.connected and (link.last_status_s is None or now - link.last_status_s > self.lost_after_s):
            link.connected = False
            self.status = None  # nothing of a silent engine is shown as if current
            self._last_oa = None
            return [self.link_message(now)]
        return []

    def link_message(self, now: float) -> dict:
        return {"type": "link", "link": self.link.as_json(now, self.lost_after_s)}

    def snapshot(self, now: float) -> dict:
        return {
            "type": "snapshot",
            "link": self.link.as_json(now, self.lost_after_s),
            "status": self.status,
            "shots": [r.as_json() for r in self.shots.rows()],
            "live": self.live,
            "progress": self.progress,
            "fields": [f.as_dict() for f in SHOT_FIELDS],
            "lost_after_s": self.lost_after_s,
        }

    def _on_status(self, ev: StatusEvent, now: float) -> list[dict]:
        s = ev.status
        rate = None
        if self._last_oa is not None and s.utime > self._last_oa[0]:
            rate = (s.oa_samples - self._last_oa[1]) / ((s.utime - self._last_oa[0]) * 1e-6)
        elif self.status is not None:
            rate = self.status.get("oa_rate_hz")  # a status of the same instant (a state change)
        self._last_oa = (s.utime, s.oa_samples)
        self.link.connected = True
        self.link.ever = True
        self.link.last_status_s = ev.arrival_s
        self.status = status_json(ev, rate)
        self.status["telemetry_dropped"] = self.telemetry_dropped
        return [{"type": "status", "status": self.status, "link": self.link.as_json(now, self.lost_after_s)}]

    def _on_telemetry(self, ev: TelemetryEvent) -> list[dict]:
        self.telemetry_dropped = ev.dropped
        if self.live is None or self.live["shot_id"] != ev.shot_id:
            self.live = {"shot_id": ev.shot_id, "ended": False, "marks": None, **{c: [] for c in LIVE_COLUMNS}}
        live = self.live
        for c in LIVE_COLUMNS:
            live[c].extend(getattr(ev, c))
        return [
            {
                "type": "telemetry",
                "shot_id": ev.shot_id,
                "first_index": ev.first_index,
                **{c: getattr(ev, c) for c in LIVE_COLUMNS},
                "dropped": ev.dropped,
            }
        ]

    def _on_result(self, ev: ResultEvent) -> list[dict]:
        row = ev.row
        self.shots.add(row)
        msg = {"type": "result", "shot": row.as_json(), "trace": None}
        if row.rows:
            # The whole trace with the result: the drawing ends complete even if telemetry rows were lost.
            tr = row.trace
            trace = {c: (json_floats(tr[c]) if c != "state" else [int(v) for v in tr[c]]) for c in LIVE_COLUMNS}
            shown = msg["shot"]
            marks = {
                k: shown[k]
                for k in ("aim_c", "t_rise_ms", "peak_t_ms", "peak_temperature_c", "overshoot_pct", "dose_target")
            }
            self.live = {"shot_id": row.shot_id, "ended": True, "marks": marks, **trace}
            msg["trace"] = self.live
        return [msg]
