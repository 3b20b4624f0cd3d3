"""A campaign's progress on the transport (retherm.campaign.progress): the messages a console hears,
over real LCM udpm (ttl=0, a test-only group and port) inside this process."""

from __future__ import annotations

import math

import lcm
import pytest
from retherm.campaign.progress import ProgressPublisher
from retherm.campaign_progress_t import campaign_progress_t
from retherm.transport import CAMPAIGN_PROGRESS, check_lcm_url


def heard_while(url: str, publish) -> list[campaign_progress_t]:
    """The progress messages heard on `url` while `publish(lc)` runs."""
    lc = lcm.LCM(check_lcm_url(url))
    heard = []
    lc.subscribe(CAMPAIGN_PROGRESS, lambda _c, data: heard.append(campaign_progress_t.decode(data)))
    publish(lc)
    while lc.handle_timeout(200) > 0:  # multicast loops back to this process
        pass
    return heard


def test_each_shot_is_announced_at_its_start_and_end_counted_over_the_campaign(lcm_url):
    def campaign(lc):
        p = ProgressPublisher(lc, "campaign-1", shots_total=3)
        p.starting("paper_pid", 0, "site-a", 40.0)
        p.shot_done("DONE", attempts=1)
        p.starting("paper_pid", 1, "site-b", 50.0)
        p.shot_done("FAULT", attempts=3)  # two repeats after host stalls, then a fault
        p.finish()

    heard = heard_while(lcm_url, campaign)
    assert [(m.shots_done, m.site, m.faults, m.repeats, m.finished) for m in heard] == [
        (0, "site-a", 0, 0, False),
        (1, "site-a", 0, 0, False),
        (1, "site-b", 0, 0, False),
        (2, "site-b", 1, 2, False),
        (2, "site-b", 1, 2, True),
    ]
    assert all(m.label == "campaign-1" and m.config == "paper_pid" and m.shots_total == 3 for m in heard)
    assert [m.aim_c for m in heard[1:3]] == [40.0, 50.0] and heard[3].site_index == 1
    assert all(m.utime > 0 for m in heard)


def test_before_the_first_shot_the_aim_is_unknown_and_a_negative_total_is_refused(lcm_url):
    heard = heard_while(lcm_url, lambda lc: ProgressPublisher(lc, "c", 0).finish())
    assert len(heard) == 1 and heard[0].finished and math.isnan(heard[0].aim_c)
    with pytest.raises(ValueError, match="shots_total = -1"):
        ProgressPublisher(None, "c", -1)
