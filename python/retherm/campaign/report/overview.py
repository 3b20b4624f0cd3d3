"""The title and summary of the report, and section 1: how to rerun the campaign (the command, the seeds, the
config files with their sha256, the versions, the machine)."""

from __future__ import annotations

from pathlib import Path

from retherm.campaign.store import Campaign

from .fmt import num, rel_repo, sig
from .inputs import ConfigFile
from .render import Doc

_MODE_TEXT = {
    "lcm": "over LCM with the real engine and plant processes (recorded by lcm-logger)",
    "sim": "simulated through the bindings (the engine's own code, simulated time)",
}
_SOURCE_TEXT = {"paper band": "the paper's band (tau uniform over Table 1's range, kappa within Eq. 4's band)"}
_SEED_RULE = {
    "sim": "probe seed of a shot = seed x 1000003 + 1000 x site index + aim index + 1",
    "lcm": "plant seed of a site = seed x 1000 + site index + 1",
}


def title(cdir: Path) -> str:
    return f"Treatment campaign {cdir.resolve().name}"


def summary(doc: Doc, camp: Campaign, cdir: Path) -> None:
    """The title and a paragraph: the shots, sites, aims, configs, how they ran and how many ended DONE."""
    meta = camp.meta
    sites = {s.site_index for s in camp.shots}
    aims = sorted({s.aim_c for s in camp.shots}) or list(meta.get("aims_c", []))
    mode = meta.get("mode", "?")
    mode_text = _MODE_TEXT.get(mode, mode)
    n_done = sum(1 for s in camp.shots if s.outcome == "DONE")
    doc.h(1, title(cdir))
    source = meta.get("site_source", "?")
    source = _SOURCE_TEXT.get(source, source)
    doc.p(
        f"{len(camp.shots)} shots: {len(sites)} sites x {len(aims)} aims ({', '.join(f'{a:g}' for a in aims)} degC)"
        f" x {len(camp.configs())} configs ({', '.join(camp.configs())}), {mode_text}, on {meta.get('date', '?')}"
        f" in {num(meta.get('wall_s'), 1)} s wall time. Sites from {source}; OA probe noise"
        f" {sig(meta.get('noise_c'))} degC per sample, {sig(meta.get('duration_ms'))} ms closed loop per shot from"
        f" {sig(meta.get('start_c'))} degC. {n_done} of {len(camp.shots)} shots ended DONE."
    )


def _where(meta: dict) -> str:
    """Where to run the campaign's command from."""
    git = meta.get("git") or ""
    if git:
        return f"from the repository root at git revision `{git}` (`git checkout {git.removesuffix('-dirty')}`)"
    if str(meta.get("command", "")).startswith("retherm-campaign"):
        version = (meta.get("versions") or {}).get("retherm", "?")
        return f"with the retherm {version} wheel installed, in any directory"
    return "from the repository root (the campaign was not run from a git checkout)"


def _rerun_items(meta: dict, cdir: Path) -> list[str]:
    items = []
    if (meta.get("git") or "").endswith("-dirty"):
        items.append(
            "**The checkout had uncommitted changes** when the campaign ran: the revision alone does not"
            " reproduce it; the configs' sha256 below identify the configs it ran."
        )
    seed_rule = _SEED_RULE.get(meta.get("mode"), "")
    items.append(
        f"Seed {meta.get('seed', '?')} (the sites and the probe noise; {seed_rule}); every shot's seed is"
        " in shots.csv's `seed` column."
        if seed_rule
        else f"Seed {meta.get('seed', '?')}; every shot's seed is in shots.csv's `seed` column."
    )
    if meta.get("lcm_url"):
        items.append(
            f"LCM URL `{meta['lcm_url']}`; the traffic of each config is in `lcm/<config>/<site>.lcmlog`, the"
            " processes' output in `logs/<config>/`."
        )
    items.append(
        f"This report: `python -m retherm.campaign.report {cdir}`"
        + (f" --models {meta['models']}" if meta.get("models") else "")
        + " (or `tools/report.py`)."
    )
    return items


def rerun_section(doc: Doc, camp: Campaign, files: list[ConfigFile], cdir: Path) -> None:
    meta = camp.meta
    doc.h(2, "1. How to rerun")
    doc.p(f"The command, {_where(meta)}; the `--out` directory must not hold a campaign yet, so give a new one:")
    doc.pre(meta.get("command", "(campaign.json records no command)"))
    doc.ul(_rerun_items(meta, cdir))
    doc.table(
        ["config", "file", "sha256", "the file now"],
        [
            [
                cf.entry["label"],
                f"`{rel_repo(cf.entry.get('path', '?'))}`",
                f"`{cf.entry.get('sha256', '?')}`",
                cf.status,
            ]
            for cf in files
        ],
        "The config files of the campaign",
        numeric=False,
    )
    v = meta.get("versions") or {}
    doc.table(["package", *v.keys()], [["version", *v.values()]], "Versions")
    m = meta.get("machine") or {}
    doc.p("Machine: " + ", ".join(f"{k} {v}" for k, v in m.items()) + "." if m else "Machine: not recorded.")
