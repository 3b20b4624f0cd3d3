"""The report of a campaign directory: its inputs read, its sections in order, written as Markdown and HTML."""

from __future__ import annotations

from pathlib import Path

from retherm.campaign import stats
from retherm.campaign.store import Campaign
from retherm.outputs import write_text_atomically

from .controllers import controllers_section
from .dose import dose_section
from .figures import figures_section, remove_stale_figures
from .inputs import find_config, load_campaign_dir, load_identification, models_path, power_limits, read_config
from .logs import log_identification_section
from .notes import notes_section
from .overview import rerun_section, summary, title
from .render import Doc, render_html, render_md
from .tables import table1_section, table2_section


def _stop_notes(camp: Campaign) -> list[str]:
    """What the notes say of a campaign that stopped early, or before some config."""
    meta, notes = camp.meta, []
    if meta.get("status") in ("failed", "interrupted"):
        notes.append(
            f"**The campaign stopped ({meta['status']}) after {len(camp.shots)} of"
            f" {meta.get('shots_planned', '?')} planned shots** ({meta.get('error')}): everything here is of the"
            " shots treated before it stopped."
        )
    empty = [label for label in camp.configs() if not camp.of(label)]
    if empty:
        notes.append(f"No shots of {', '.join(empty)} (the campaign stopped before them).")
    return notes


def build_report(campaign_dir: Path | str, models: Path | None = None) -> tuple[Doc, Campaign]:
    """Read the campaign, write the figures to ``<dir>/figures/`` and return the document."""
    cdir = Path(campaign_dir)
    camp = load_campaign_dir(cdir)
    meta = camp.meta
    notes: list[str] = []
    mpath = models_path(meta, Path(models) if models is not None else None, cdir, notes)
    ident = load_identification(mpath) if mpath is not None else None
    files = [find_config(e, cdir) for e in meta["configs"]]
    for cf in files:
        read_config(cf)
    limits = power_limits(files)
    st_by = {label: stats.config_stats(camp.of(label), limits[label]) for label in camp.configs() if camp.of(label)}
    notes += _stop_notes(camp)

    doc = Doc()
    summary(doc, camp, cdir)
    rerun_section(doc, camp, files, cdir)
    table1_section(doc, camp, ident)
    controllers_section(doc, files)
    table2_section(doc, camp, st_by, limits)
    figdir = cdir / "figures"
    made = dose_section(doc, camp, figdir)
    made += figures_section(doc, camp, figdir, limits, ident)
    log_identification_section(doc, camp, cdir, figdir, made, notes)
    remove_stale_figures(figdir, made)
    notes_section(doc, camp, st_by, limits, notes)
    return doc, camp


def write_report(campaign_dir: Path | str, models: Path | None = None) -> tuple[Path, Path]:
    """Write ``report.md`` (figures in ``figures/``) and the self-contained ``report.html`` of a campaign.

    Parameters
    ----------
    campaign_dir : path
        A directory written by ``tools/campaign.py``.
    models : path, optional
        A ``tools/identify.py`` models file for Table 1 (default: campaign.json's ``models``).

    Raises
    ------
    CampaignFormatError
        The directory, campaign.json, shots.csv or a traces file cannot be read (the message names it).
    ReportInputError
        The models file cannot be read.
    """
    cdir = Path(campaign_dir)
    doc, _camp = build_report(cdir, models)
    md, page = cdir / "report.md", cdir / "report.html"
    write_text_atomically(md, render_md(doc, cdir))
    write_text_atomically(page, render_html(doc, title(cdir)))
    return md, page
