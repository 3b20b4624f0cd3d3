"""Treatment campaigns: many sites, every aim, one or more configs, over LCM or simulated.

- :mod:`.sites` where the sites come from (the paper's band, a truth file, identified models),
- :mod:`.figures` the figures of one shot from its trace (one function for every source),
- :mod:`.sim_runner` / :mod:`.lcm_runner` the two ways to treat them,
- :mod:`.stats` Table 2 and the worst cases, :mod:`.store` the campaign on disk,
- :mod:`.report` report.md and report.html, :mod:`.cli` ``tools/campaign.py``.
"""
