"""The report of a campaign: ``report.md`` and the same content as a self-contained ``report.html``.

:func:`write_report` reads a campaign directory (:func:`retherm.campaign.store.load_campaign`)
and writes, in this order: a summary and how to rerun it (the command, seeds,
git revision, versions, the config files with their sha256, the machine);
Table 1 (of the identification when a models file is known, else of the
treated sites) beside the paper's; the controllers (gains or model-based
settings, prefilter, power limit, gamma and margins from the config's
``[provenance]`` or computed over the paper's band); Table 2 per config and
per aim beside the paper's, the worst case over sites, faults, host-stall
repeats and shots above the power limit; the figures (PNG in
``<dir>/figures/``, embedded as base64 in the HTML); and notes.

Every figure is computed from the campaign's own data. The report is one list
of blocks rendered twice (Markdown and HTML), so both say the same.

The modules: :mod:`.inputs` (the campaign directory, its config files, the
models file), :mod:`.overview` (the summary and section 1), :mod:`.tables`
(Table 1 and Table 2, sections 2 and 4), :mod:`.controllers` (section 3),
:mod:`.figures` (section 5), :mod:`.logs` (section 6), :mod:`.notes`
(section 7), :mod:`.fmt` (numbers in text), :mod:`.render` (the document,
Markdown and HTML), :mod:`.build` (the sections in order, the files written)
and :mod:`.cli` (the command line).

Command line::

    python -m retherm.campaign.report DIR [--models FILE]     # or tools/report.py

Exit status: 0 the report was written, 2 bad input (not a campaign
directory, a broken shots.csv or traces file, an unreadable models file).
"""

from __future__ import annotations

from .build import build_report, write_report
from .cli import main
from .controllers import ROBUST_GRID as ROBUST_GRID
from .figures import DPI as DPI
from .figures import FIGURE_FILES as FIGURE_FILES
from .fmt import MAX_LISTED as MAX_LISTED
from .inputs import ConfigFile as ConfigFile
from .inputs import Identification as Identification
from .inputs import ReportInputError
from .inputs import load_identification as load_identification
from .render import Doc as Doc
from .render import render_html as render_html
from .render import render_md as render_md

__all__ = ["ReportInputError", "write_report", "build_report", "main"]
