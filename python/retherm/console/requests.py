"""What the console's page may ask of the engine, checked at the edge.

The console checks that a shot request is made of finite numbers within
plain physical bounds (:data:`SHOT_FIELDS`, which the page also receives and
checks before sending); whether the engine will treat it (the aim against the
config's temperature limit, the duration against the irradiation cap, the
engine being idle) is the engine's own decision, whose rejection reason the
page shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


class RequestError(ValueError):
    """A request from the page that the console refuses; the message says why."""


@dataclass(frozen=True)
class FieldRange:
    """An accepted number: `low` <= x <= `high`, or strictly where `*_open`."""

    name: str
    unit: str
    low: float
    high: float
    low_open: bool = False
    high_open: bool = False
    default: float | None = None  # None: required
    note: str = ""

    def describe(self) -> str:
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        return f"{lo}{self.low:g}, {self.high:g}{hi} {self.unit}" + (f" ({self.note})" if self.note else "")

    def admits(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        below = x < self.high if self.high_open else x <= self.high
        return above and below

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "unit": self.unit,
            "low": self.low,
            "high": self.high,
            "low_open": self.low_open,
            "high_open": self.high_open,
            "default": self.default,
            "text": self.describe(),
        }


#: the shot form's fields; the engine applies its config's tighter limits
SHOT_FIELDS = (
    FieldRange("aim_c", "degC", 0.0, 100.0, low_open=True, high_open=True, note="absolute; the config limits it"),
    FieldRange("duration_ms", "ms", 1.0, 60000.0, default=100.0),
    FieldRange("max_irradiation_ms", "ms", 0.0, 60000.0, default=0.0, note="0: the config's limit"),
    FieldRange(
        "dose_target", "Omega", 0.0, 1e6, default=0.0, note="0: none; else the irradiation ends at this thermal dose"
    ),
)


@dataclass(frozen=True)
class ShotForm:
    """A shot request that passed the console's checks (the engine still judges it)."""

    aim_c: float
    duration_ms: float
    max_irradiation_ms: float
    dose_target: float = 0.0


def parse_shot_request(body) -> ShotForm:
    """The shot of a JSON body ``{"aim_c": .., "duration_ms": .., "max_irradiation_ms": .., "dose_target": ..}``.

    Raises
    ------
    RequestError
        Not an object, an unknown field, a missing aim, a value that is not a
        finite number or outside its range: the message names the field, the
        value and the range.
    """
    if not isinstance(body, dict):
        raise RequestError(f"a shot request is a JSON object of {', '.join(f.name for f in SHOT_FIELDS)}")
    known = {f.name for f in SHOT_FIELDS}
    unknown = sorted(set(body) - known)
    if unknown:
        raise RequestError(f"unknown field {unknown[0]!r} in the shot request (known: {', '.join(sorted(known))})")
    values = {}
    for f in SHOT_FIELDS:
        if f.name not in body or body[f.name] is None:
            if f.default is None:
                raise RequestError(f"{f.name} is required: a number in {f.describe()}")
            values[f.name] = f.default
            continue
        x = body[f.name]
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise RequestError(f"{f.name} = {x!r} is not a number: must be in {f.describe()}")
        x = float(x)
        if not math.isfinite(x) or not f.admits(x):
            raise RequestError(f"{f.name} = {x:g} is out of range: must be in {f.describe()}")
        values[f.name] = x
    return ShotForm(**values)


def parse_reset_request(body) -> None:
    """A RESET must be confirmed: ``{"confirm": true}``.

    Raises
    ------
    RequestError
        Without the confirmation.
    """
    if not isinstance(body, dict) or body.get("confirm") is not True:
        raise RequestError('RESET clears a latched fault: confirm it with {"confirm": true}')
