"""A campaign's progress on the transport: one small ``campaign_progress_t`` on
``RETHERM_CAMPAIGN_PROGRESS`` when a shot starts and when it ends, for an
operator's console (retherm.console) to show. Informational: nothing acts on it,
and a campaign runs the same without a listener.
"""

from __future__ import annotations

import time

from retherm.campaign_progress_t import campaign_progress_t
from retherm.transport import CAMPAIGN_PROGRESS


class ProgressPublisher:
    """Publishes the progress of a campaign of `shots_total` shots named `label`.

    Parameters
    ----------
    lc : lcm.LCM
        The campaign's LCM (its EngineClient's ``lc``), on the engine's URL.
    label : str
        The campaign's name (its output directory's name).
    shots_total : int
        Shots planned over every config.
    """

    def __init__(self, lc, label: str, shots_total: int):
        if shots_total < 0:
            raise ValueError(f"shots_total = {shots_total} must be >= 0")
        self._lc = lc
        self.message = campaign_progress_t()
        self.message.label = label
        self.message.shots_total = shots_total
        self.message.config = ""
        self.message.site = ""
        self.message.aim_c = float("nan")

    def _publish(self) -> None:
        self.message.utime = int(time.time() * 1e6)
        self._lc.publish(CAMPAIGN_PROGRESS, self.message.encode())

    def starting(self, config: str, site_index: int, site: str, aim_c: float) -> None:
        """A shot of `config` at `aim_c` on site `site` (number `site_index`) is under way."""
        m = self.message
        m.config, m.site_index, m.site, m.aim_c = config, int(site_index), site, float(aim_c)
        self._publish()

    def shot_done(self, outcome: str, attempts: int) -> None:
        """The shot under way ended with `outcome` after `attempts` tries (repeats after host stalls)."""
        m = self.message
        m.shots_done += 1
        m.faults += outcome == "FAULT"
        m.repeats += max(0, attempts - 1)
        self._publish()

    def finish(self) -> None:
        """The campaign ended (complete or stopped)."""
        self.message.finished = True
        self._publish()
