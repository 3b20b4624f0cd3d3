"""One treated shot of a campaign: where, what, how it ended, its figures and trace."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from retherm.campaign.figures import ShotFigures
from retherm.campaign.sites import Site

#: trace arrays every shot carries (the layout of shot_result_t)
TRACE_KEYS = ("t_ms", "temperature_c", "power_mw", "state")


class CampaignError(RuntimeError):
    """The engine or a plant died, the engine stopped answering, or a simulated shot failed."""


@dataclass
class CampaignShot:
    """A shot of a campaign.

    ``figures`` are of the measured temperature (what the engine saw, as in the
    paper's experiments); ``true_figures`` of the site's true temperature where
    it is known (simulation), else None. ``attempts`` counts the tries: a shot
    stopped by a host stall is repeated, and each repetition counted.
    """

    config: str  # the config's label
    site_index: int
    site: Site
    aim_c: float
    start_c: float
    seed: int
    outcome: str  # DONE, FAULT or REJECTED
    fault: str  # fault name, "none" when DONE
    reason: str
    controller: str  # which control law ran it
    figures: ShotFigures
    true_figures: ShotFigures | None = None
    attempts: int = 1
    shot_id: int = 0  # the engine's shot id of the last attempt (over LCM; 0 in simulation)
    stall_faults: list[str] = field(default_factory=list)  # reasons of the attempts a host stall stopped
    trace: dict[str, np.ndarray] = field(default_factory=dict)
    true_temperature_c: np.ndarray | None = None  # per trace step, simulation only
    # The thermal dose Omega (docs/dose.md): the engine's, of the measured temperature, to the shot's end; the
    # site's true one to the laser-off step (simulation; over LCM from the plant's truth, campaign.true_dose);
    # the request's target (0: a fixed-time shot), whether it ended the irradiation and when (ms from loop start).
    dose: float = float("nan")
    true_dose: float = float("nan")
    dose_target: float = 0.0
    dose_reached: bool = False
    t_dose_ms: float = float("nan")
