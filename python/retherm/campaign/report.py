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

Command line::

    python -m retherm.campaign.report DIR [--models FILE]     # or tools/report.py

Exit status: 0 the report was written, 2 bad input (not a campaign
directory, a broken shots.csv or traces file, an unreadable models file).
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import html
import json
import math
import os
import re
import sys
import time
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from retherm import configs, paper
from retherm.campaign import stats
from retherm.campaign.provenance import sha256_file
from retherm.campaign.shot import CampaignShot
from retherm.campaign.store import Campaign, CampaignFormatError, load_campaign
from retherm.locations import checkout, output_root
from retherm.outputs import write_text_atomically

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

__all__ = ["ReportInputError", "write_report", "build_report", "main"]

#: the figures this module writes to <dir>/figures/ (a rebuild removes those it no longer makes)
FIGURE_FILES = (
    "fig_log_data.png",
    "fig_log_validation.png",
    "fig_sites.png",
    "fig_population.png",
    "fig_correlation.png",
    "fig_representative.png",
    "fig_power_limit.png",
    "fig_t99_bound.png",
    "fig_box.png",
)
#: grids of the robustness figures computed for a PID config without [provenance]
ROBUST_GRID = {"worst_case": (60, 9, 4), "robust_stability_n_tau": 400, "margins": (25, 5)}
#: shots listed at most in a table of faults or repeats
MAX_LISTED = 40
DPI = 110


class ReportInputError(ValueError):
    """A models file or campaign directory the report cannot use; the message names the file."""


# --------------------------------------------------------------------------------------------------
# the document: one list of blocks, rendered as Markdown and as HTML


@dataclass
class Doc:
    blocks: list = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def ul(self, items) -> None:
        items = [i for i in items if i]
        if items:
            self.blocks.append(("ul", items))

    def pre(self, text: str) -> None:
        self.blocks.append(("pre", text))

    def table(self, head, rows, caption: str = "", numeric: bool = True) -> None:
        """numeric: right-align the cells that are numbers (False: a table of text, all left)."""
        self.blocks.append(("table", [str(h) for h in head], [[str(c) for c in r] for r in rows], caption, numeric))

    def fig(self, path: Path, caption: str) -> None:
        self.blocks.append(("fig", path, caption))


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_md(doc: Doc, base: Path) -> str:
    out = []
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            out.append("#" * b[1] + " " + b[2])
        elif kind == "p":
            out.append(b[1])
        elif kind == "ul":
            out.append("\n".join(f"- {i}" for i in b[1]))
        elif kind == "pre":
            out.append("```\n" + b[1] + "\n```")
        elif kind == "table":
            _, head, rows, caption, numeric = b
            lines = [f"*{caption}*", ""] if caption else []
            lines.append("| " + " | ".join(_md_cell(h) for h in head) + " |")
            lines.append("|" + "|".join("---" if i == 0 or not numeric else "---:" for i in range(len(head))) + "|")
            lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
            out.append("\n".join(lines))
        elif kind == "fig":
            rel = os.path.relpath(b[1], base)
            out.append(f"![{Path(b[1]).stem}]({rel})\n\n*{b[2]}*")
    return "\n\n".join(out) + "\n"


_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1150px; margin: 2em auto;
       padding: 0 1em; color: #1b1b1b; line-height: 1.45; }
h1 { border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #bbb; padding-bottom: .15em; margin-top: 2em; }
table { border-collapse: collapse; margin: .6em 0 1.2em 0; font-size: 0.92em; }
th, td { border: 1px solid #c8c8c8; padding: .25em .6em; vertical-align: top; }
th { background: #eef1f5; text-align: left; }
td { text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr:nth-child(even) td { background: #fafafa; }
caption { caption-side: top; text-align: left; font-style: italic; padding-bottom: .3em; }
pre { background: #f4f4f4; padding: .6em; overflow-x: auto; white-space: pre-wrap; word-break: break-all; }
code { background: #f4f4f4; padding: 0 .2em; font-size: 0.95em; }
figure { margin: 1em 0 1.6em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-style: italic; font-size: 0.92em; }
.warn { color: #a00; font-weight: bold; }
"""


#: a table cell that is a number, a count, a ratio n/m, a range or a mean +- std: right-aligned
_NUMERIC = re.compile(r"^[-+]?(\d[\d.]*|inf|n/a|never)(\s*(\+-|/|-)\s*[-+]?\d[\d.]*)?( \(\d+ shots?\))?$|^\[.*\]$")


def _inline_html(text: str) -> str:
    t = html.escape(text, quote=False)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r'<strong class="warn">\1</strong>', t)


def render_html(doc: Doc, title: str) -> str:
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
    ]
    for b in doc.blocks:
        kind = b[0]
        if kind == "h":
            out.append(f"<h{b[1]}>{_inline_html(b[2])}</h{b[1]}>")
        elif kind == "p":
            out.append(f"<p>{_inline_html(b[1])}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline_html(i)}</li>" for i in b[1]) + "</ul>")
        elif kind == "pre":
            out.append(f"<pre>{html.escape(b[1], quote=False)}</pre>")
        elif kind == "table":
            _, head, rows, caption, numeric = b
            t = ["<table>"]
            if caption:
                t.append(f"<caption>{_inline_html(caption)}</caption>")
            t.append("<tr>" + "".join(f"<th>{_inline_html(h)}</th>" for h in head) + "</tr>")
            t += [
                "<tr>"
                + "".join(
                    f'<td class="num">{_inline_html(c)}</td>'
                    if numeric and j and _NUMERIC.match(c)
                    else f"<td>{_inline_html(c)}</td>"
                    for j, c in enumerate(r)
                )
                + "</tr>"
                for r in rows
            ]
            t.append("</table>")
            out.append("\n".join(t))
        elif kind == "fig":
            data = base64.b64encode(Path(b[1]).read_bytes()).decode("ascii")
            cap = _inline_html(b[2])
            out.append(
                f'<figure><img alt="{html.escape(Path(b[1]).stem)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{cap}</figcaption></figure>"
            )
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------------------------------
# small formatting helpers


def _num(v, prec: int = 2, never: str = "n/a") -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(v):
        return never
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.{prec}f}"


def _g(v, digits: int = 5) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    return f"{v:.{digits}g}" if math.isfinite(v) else _num(v)


def _rel_repo(path: str | Path) -> str:
    """`path` relative to the checkout (outside one: to the current directory) when inside it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(output_root().resolve()))
    except (ValueError, OSError):
        return str(p)


def _ms(v) -> str:
    return f"{v:.1f} ms" if math.isfinite(v) else "never" if math.isnan(v) else "inf"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _fault_text(faults: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(faults.items())) if faults else "none"


# --------------------------------------------------------------------------------------------------
# inputs: the campaign, the config files, the models file


def _load(campaign_dir: Path) -> Campaign:
    if not campaign_dir.is_dir():
        raise CampaignFormatError(f"{campaign_dir}: no such campaign directory")
    try:
        camp = load_campaign(campaign_dir)
    except CampaignFormatError:
        raise
    except KeyError as exc:  # campaign.json without configs or labels, a traces file without an array
        raise CampaignFormatError(f"{campaign_dir}: campaign.json or a file in traces/ lacks {exc}") from exc
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise CampaignFormatError(f"{campaign_dir}: cannot read a file in traces/ ({exc})") from exc
    meta = camp.meta
    if not isinstance(meta.get("configs"), list) or not all("label" in c for c in meta["configs"]):
        raise CampaignFormatError(f"{campaign_dir / 'campaign.json'}: 'configs' must be a list of configs with labels")
    labels = set(camp.configs())
    strange = sorted({s.config for s in camp.shots} - labels)
    if strange:
        raise CampaignFormatError(
            f"{campaign_dir / 'shots.csv'}: shots of configs {strange} that campaign.json"
            f" does not list ({sorted(labels)})"
        )
    return camp


def _candidates(path_text: str, campaign_dir: Path) -> list[Path]:
    p = Path(path_text)
    if p.is_absolute():
        return [p]
    root = checkout()
    return [Path.cwd() / p, *([root / p] if root is not None else []), campaign_dir / p]


def _shipped_config(name: str) -> list[Path]:
    """The shipped config of that file name, if retherm has one (retherm.configs)."""
    try:
        return [configs.config_dir() / name]
    except FileNotFoundError:
        return []


@dataclass
class ConfigFile:
    entry: dict  # campaign.json's config entry
    path: Path | None  # a file with the recorded sha256, None if none found
    status: str  # what the report says about the file
    cfg: object = None  # retherm._core.EngineConfig
    toml: dict = field(default_factory=dict)


def _find_config(entry: dict, campaign_dir: Path) -> ConfigFile:
    want = entry.get("sha256", "")
    recorded = entry.get("path", "")
    cands = _candidates(recorded, campaign_dir) if recorded else []
    first = next((c for c in cands if c.is_file()), None)
    extra = [campaign_dir / "configs" / f"{entry['label']}.toml"]
    if recorded:
        extra += _shipped_config(Path(recorded).name)
    for c in [*cands, *extra]:
        try:
            if c.is_file() and sha256_file(c) == want:
                status = "unchanged" if c in cands else f"moved: the same file is {_rel_repo(c)}"
                return ConfigFile(entry, c, status)
        except OSError:
            continue
    if first is not None:
        return ConfigFile(entry, None, "**changed since the campaign** (its sha256 differs): settings not shown")
    return ConfigFile(entry, None, "**missing**: settings not shown")


def _read_config(cf: ConfigFile) -> None:
    if cf.path is None:
        return
    from retherm import _core

    text = cf.path.read_text()
    try:
        cf.cfg = _core.ParseEngineConfig(text, str(cf.path))
        cf.toml = tomllib.loads(text)
    except (ValueError, RuntimeError, tomllib.TOMLDecodeError) as exc:
        cf.status = f"**not readable now** ({exc})"
        cf.cfg, cf.path = None, None


@dataclass
class Identification:
    path: Path
    sha256: str
    structure: str
    summary: dict
    correlation: dict
    models: list  # SimpleNamespace(tau_ms, kappa, bfr, flags) of the chosen model of each data set
    failed: int


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _stat_ok(d) -> bool:
    return isinstance(d, dict) and (
        all(_is_num(d.get(k)) for k in ("min", "max", "mean", "std"))
        or all(d.get(k) is None for k in ("min", "max", "mean", "std"))
    )


def load_identification(path: Path | str) -> Identification:
    """The chosen models, Table 1 summary and correlation of a ``tools/identify.py`` models file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        doc = json.loads(raw)
        sets = doc["datasets"]
        models = []
        for s in sets:
            chosen = s.get("chosen") or doc.get("select")
            m = (s.get("models") or {}).get(chosen) if chosen else None
            if not m:
                continue

            def val(key, m=m):
                v = m.get(key)
                return float(v) if v is not None else math.nan

            if not all(math.isfinite(val(k)) for k in ("tau_ms", "kappa")):
                name = s.get("name", "?")
                raise ValueError(f"data set {name!r}: its {chosen} model has no finite tau_ms and kappa")
            models.append(
                SimpleNamespace(
                    name=s.get("name", "?"),
                    structure=chosen,
                    tau_ms=val("tau_ms"),
                    kappa=val("kappa"),
                    bfr=val("bfr"),
                    flags=list(m.get("flags") or []),
                )
            )
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ReportInputError(f"{path}: not a models file of tools/identify.py ({type(exc).__name__}: {exc})") from exc
    from retherm.sysid.population import PAPER_CORRELATION, table1

    summary = doc.get("summary")
    if not (isinstance(summary, dict) and all(_stat_ok(summary.get(k)) for k in ("bfr", "tau_ms", "kappa"))):
        summary = table1(models)  # the file's own summary is missing or malformed: the same from its models
    corr = doc.get("correlation")
    if not (isinstance(corr, dict) and all(_is_num(corr.get(k)) for k in ("slope_per_s", "intercept", "band"))):
        corr = {"slope_per_s": None, "note": "none in the file"}
    corr = {"method": "?", **corr, "paper": PAPER_CORRELATION}
    structures = sorted({m.structure for m in models})
    return Identification(
        path,
        hashlib.sha256(raw).hexdigest(),
        "/".join(structures) or "?",
        summary,
        corr,
        models,
        len(doc.get("failed") or {}),
    )


def _models_path(meta: dict, models: Path | None, campaign_dir: Path, notes: list[str]) -> Path | None:
    if models is not None:
        if not Path(models).is_file():
            raise ReportInputError(f"{models}: no such models file")
        if meta.get("models") and Path(meta["models"]).name != Path(models).name:
            notes.append(
                f"Table 1 is of `{models}` (given to the report), not of `{meta['models']}` that the"
                " campaign drew its sites from."
            )
        return Path(models)
    if not meta.get("models"):
        return None
    for c in _candidates(meta["models"], campaign_dir):
        if c.is_file():
            return c
    notes.append(
        f"The models file `{meta['models']}` the campaign drew its sites from is not found now: Table 1 is"
        " of the treated sites; pass `--models FILE` to the report to show the identification."
    )
    return None


# --------------------------------------------------------------------------------------------------
# the controllers


def _pid_robustness(pid) -> dict:
    """gamma (d channel, paper weights, output disturbance), robust stability and margins over the paper's band."""
    from retherm.synthesis import LoopFamily, UncertaintySet, hinfnorm_slicot, worst_case
    from retherm.synthesis.verify import margins, robust_stability

    t0 = time.perf_counter()
    uset = UncertaintySet.paper()
    n_tau, n_kappa, n_refine = ROBUST_GRID["worst_case"]
    wc = worst_case(pid, uset, n_tau=n_tau, n_kappa=n_kappa, n_refine=n_refine)
    gamma = wc.gamma
    if math.isfinite(gamma):
        gamma = float(hinfnorm_slicot(LoopFamily([wc.tau_ms], [wc.kappa]).state_space(0, pid))[0])
    rs = robust_stability(pid, uset, n_tau=ROBUST_GRID["robust_stability_n_tau"])
    mg = margins(pid, uset, *ROBUST_GRID["margins"])
    return {
        "gamma": gamma,
        "worst_plant_tau_ms": wc.tau_ms,
        "worst_plant_kappa": wc.kappa,
        "robustly_stable": rs.stable,
        "kappa_gain_margin": rs.gain_margin_up,
        "phase_margin_deg": mg.phase_margin_deg,
        "delay_margin_ms": mg.delay_margin_ms,
        "ms": mg.ms,
        "seconds": time.perf_counter() - t0,
    }


def _enum_name(v) -> str:
    return str(v).split(".")[-1].removeprefix("k")


_CONTROLLER_ROWS = (
    "type",
    "file",
    "Kp (mW/degC)",
    "Ti (ms)",
    "Td (ms)",
    "PID forms",
    "prefilter W_R(z)",
    "power limit P_lim (mW)",
    "model-based candidate set",
    "model-based estimator",
    "gamma (worst case over the band)",
    "gamma of the paper's PID",
    "worst plant tau / kappa",
    "robustly stable",
    "kappa gain margin",
    "phase margin (deg)",
    "delay margin (ms)",
    "Ms = max ||S||",
    "design figures ([provenance])",
    "figures from",
    "settings",
)


def _list(v, digits: int = 5) -> str:
    return "[" + ", ".join(_g(x, digits) for x in v) + "]"


def _controllers(doc: Doc, camp: Campaign, files: list[ConfigFile]) -> None:
    doc.h(2, "3. The controllers")
    labels = [cf.entry["label"] for cf in files]
    rows: dict[str, list[str]] = {}

    def put(name, i, value):
        assert name in _CONTROLLER_ROWS, name
        rows.setdefault(name, ["-"] * len(files))[i] = value

    computed: dict[tuple, dict] = {}
    computed_for = []
    for i, cf in enumerate(files):
        e = cf.entry
        put("file", i, f"`{_rel_repo(e.get('path', '?'))}` ({cf.status})")
        put("type", i, str(e.get("controller", "?")))
        put("power limit P_lim (mW)", i, _num(e.get("power_max_mw"), 1))
        if cf.cfg is None:
            put("settings", i, "not shown: no file with the recorded sha256")
            continue
        cfg = cf.cfg
        prov = cf.toml.get("provenance") if isinstance(cf.toml.get("provenance"), dict) else {}
        kind = _enum_name(cfg.controller_type)
        if kind != e.get("controller"):
            put("type", i, f"{e.get('controller', '?')} (campaign.json), {kind} (the file)")
        fallback = "" if kind == "Pid" else " (fallback)"
        pid = cfg.pid
        put("Kp (mW/degC)", i, _g(pid.kp_mw_per_c) + fallback)
        put("Ti (ms)", i, _g(pid.ti_s * 1e3) + fallback)
        put("Td (ms)", i, _g(pid.td_s * 1e3) + fallback)
        put(
            "PID forms",
            i,
            f"{_enum_name(pid.integrator)} integrator, {_enum_name(pid.derivative)} derivative,"
            f" anti-windup {_enum_name(pid.anti_windup)}",
        )
        num, den = list(cfg.prefilter.num), list(cfg.prefilter.den)
        if num and sum(den):
            put("prefilter W_R(z)", i, f"num {_list(num, 4)}, den {_list(den)} (DC gain {_g(sum(num) / sum(den), 4)})")
        else:
            put("prefilter W_R(z)", i, "none")
        if not math.isclose(cfg.limits.power_max_mw, float(e.get("power_max_mw", math.nan))):
            put(
                "power limit P_lim (mW)",
                i,
                f"{_num(e.get('power_max_mw'), 1)} (campaign.json), {_num(cfg.limits.power_max_mw, 1)} (the file)",
            )
        if kind == "ModelBased":
            mb = cfg.model_based
            put(
                "model-based candidate set",
                i,
                f"tau [{_g(mb.tau_min_ms, 4)}, {_g(mb.tau_max_ms, 4)}] ms, kappa [{_g(mb.kappa_min_c_per_mw, 3)},"
                f" {_g(mb.kappa_max_c_per_mw, 3)}] degC/mW, kappa = {_g(mb.slope_c_per_mw_s, 4)} tau_s +"
                f" {_g(mb.intercept_c_per_mw, 3)} +- {_g(mb.band_c_per_mw, 3)}, widened by"
                f" {_g(mb.margin_rel * 100, 3)} %, {mb.n_tau} candidates",
            )
            put(
                "model-based estimator",
                i,
                f"noise {_g(mb.noise_c, 3)} degC (max {_g(mb.noise_max_c, 3)}), memory {_g(mb.memory_ms, 3)} ms,"
                f" prior weight {_g(mb.prior_weight, 3)}, plausibility {_g(mb.plausibility, 3)}, trim"
                f" {_g(mb.trim_time_ms, 3)} ms, overshoot margin {_g(mb.overshoot_margin_rel * 100, 3)} % +"
                f" {_g(mb.overshoot_margin_c, 3)} degC",
            )
            put(
                "gamma (worst case over the band)",
                i,
                "not defined for the model-based law (nonlinear, it adapts per shot)",
            )
            design = [
                f"{k} {_list(v, 4) if isinstance(v, list) else _g(v, 4)}"
                for k, v in prov.items()
                if k.startswith("worst_") or k in ("t_ratio_after_t99_pct", "fallbacks", "faults", "shots")
            ]
            if design:
                put("design figures ([provenance])", i, ", ".join(design))
        else:
            if "gamma" in prov:
                r = prov
            else:
                from retherm.synthesis.configio import read_pid

                p = read_pid(cfg)
                key = (p.kp_mw_per_c, p.ti_s, p.td_s, p.ts_s, p.integrator)
                if key not in computed:
                    computed[key] = _pid_robustness(p)
                r = computed[key]
                computed_for.append((labels[i], r["seconds"]))
            put("gamma (worst case over the band)", i, _g(r["gamma"], 5))
            if "gamma_paper_pid" in r:
                put("gamma of the paper's PID", i, _g(r["gamma_paper_pid"], 5))
            if "worst_plant_tau_ms" in r:
                put(
                    "worst plant tau / kappa",
                    i,
                    f"{_g(r['worst_plant_tau_ms'], 4)} ms / {_g(r.get('worst_plant_kappa'), 3)} degC/mW",
                )
            for k, name in (
                ("robustly_stable", "robustly stable"),
                ("kappa_gain_margin", "kappa gain margin"),
                ("phase_margin_deg", "phase margin (deg)"),
                ("delay_margin_ms", "delay margin (ms)"),
                ("ms", "Ms = max ||S||"),
            ):
                if k in r:
                    v = r[k]
                    put(name, i, ("yes" if v else "**NO**") if isinstance(v, bool) else _g(v, 4))
        if prov:
            src = ", ".join(f"{k} {prov[k]}" for k in ("tool", "date", "objective") if k in prov)
            band = prov.get("uncertainty_source", "")
            put(
                "figures from",
                i,
                f"the config's [provenance] ({src}; band: {band})" if band else f"the config's [provenance] ({src})",
            )
        elif kind == "Pid":
            put("figures from", i, "computed for this report over the paper's band (no [provenance] in the file)")
    doc.table(
        ["", *labels],
        [[name, *rows[name]] for name in _CONTROLLER_ROWS if name in rows],
        "Per config: the control law and its settings as the engine loads them from the file with the sha256"
        " recorded in campaign.json",
        numeric=False,
    )
    if computed_for:
        wc = ROBUST_GRID["worst_case"]
        doc.p(
            f"gamma and the margins of {', '.join(lab for lab, _ in computed_for)} were computed here with"
            " `retherm.synthesis` over the paper's band (Table 1 and Eq. 4: tau in [7.27, 77.65] ms, kappa ="
            " 17.33 tau_s + 0.36 +- 0.2 clipped to [0.33, 1.86] degC/mW), paper weights, d channel, output"
            f" disturbance: gamma by a batched search on a {wc[0]} x {wc[1]} (log tau x band offset) grid,"
            f" the {wc[2]} highest points refined by L-BFGS-B, and SLICOT ab13dd at the worst plant;"
            f" robust stability exact per tau (critical gains) on {ROBUST_GRID['robust_stability_n_tau']} tau;"
            f" phase and delay margins and Ms on a {ROBUST_GRID['margins'][0]} x {ROBUST_GRID['margins'][1]}"
            f" grid ({sum(sec for _, sec in computed_for):.1f} s in all), as tools/synth.py verifies a design"
            " (`retherm.synthesis.report.evaluate_design`, without its closed-loop shots)."
        )


# --------------------------------------------------------------------------------------------------
# Table 1


def _site_stats(camp: Campaign) -> dict:
    sites = {s.site_index: s.site for s in camp.shots} or {
        i: SimpleNamespace(**s) for i, s in enumerate(camp.meta.get("sites", []))
    }

    def st(x):
        x = np.asarray(x, dtype=float)
        return (
            {
                "min": float(x.min()),
                "max": float(x.max()),
                "mean": float(x.mean()),
                "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
            }
            if x.size
            else None
        )

    return {
        "n": len(sites),
        "tau_ms": st([s.tau_ms for s in sites.values()]),
        "kappa": st([s.kappa_c_per_mw for s in sites.values()]),
    }


def _table1(doc: Doc, camp: Campaign, ident: Identification | None) -> None:
    from retherm.sysid.population import PAPER_CORRELATION, PAPER_TABLE1

    doc.h(2, "2. Table 1: the sites")
    meta = camp.meta

    def row(name, s, p, nd=2):
        if s is None or s.get("min") is None:
            mine = ["-", "-"]
        else:
            mine = [f"[{s['min']:.{nd}f}, {s['max']:.{nd}f}]", f"{s['mean']:.{nd}f} +- {s['std']:.{nd}f}"]
        return [name, *mine, f"[{p[0]:.2f}, {p[1]:.2f}]", f"{p[2]:.2f} +- {p[3]:.2f}"]

    if ident is not None:
        s = ident.summary
        doc.p(
            f"Identification: `{_rel_repo(ident.path)}` (sha256 `{ident.sha256}`), the chosen"
            f" {ident.structure.upper()} model of each data set: {s.get('n', '?')} models in the table,"
            f" {s.get('n_excluded', '?')} excluded (flagged: poorly determined tau, or undefined),"
            f" {ident.failed} data sets failed. Beside the paper's Table 1 (528 BJ models)."
        )
        doc.table(
            ["", "identified [min, max]", "mean +- std", "paper [min, max]", "paper mean +- std"],
            [
                row("BFR %", s.get("bfr"), PAPER_TABLE1["bfr"]),
                row("tau ms", s.get("tau_ms"), PAPER_TABLE1["tau_ms"]),
                row("kappa degC/mW", s.get("kappa"), PAPER_TABLE1["kappa"]),
            ],
            "Table 1 of the identification beside the paper's",
        )
        c = ident.correlation
        p = PAPER_CORRELATION
        if c.get("slope_per_s") is not None:
            doc.table(
                ["", "slope degC/(mW s)", "intercept degC/mW", "band degC/mW", "n"],
                [
                    [
                        f"identified ({c.get('method', '?')})",
                        _num(c["slope_per_s"]),
                        _num(c["intercept"], 3),
                        _num(c["band"], 3),
                        str(c.get("n", "?")),
                    ],
                    ["paper, Eq. 4", _num(p["slope_per_s"]), _num(p["intercept"], 3), _num(p["band"], 3), "528"],
                ],
                "The tau-kappa correlation kappa = slope tau_s + intercept +- band",
            )
        else:
            doc.p(f"The models file has no fitted correlation ({c.get('note', 'none')}).")
    else:
        doc.p(
            "No identification was given (campaign.json `models` is null and the report was not given"
            " `--models`): the table is of the treated sites, beside the paper's Table 1 (528 BJ models)."
        )
    ss = _site_stats(camp)
    doc.p(
        f"The treated sites: {ss['n']}, from {meta.get('site_source', '?')}"
        + (
            " (every one drawn from the identification's unflagged BJ models)."
            if str(meta.get("site_source", "")).startswith("models")
            else "."
        )
    )
    doc.table(
        ["", "treated sites [min, max]", "mean +- std", "paper [min, max]", "paper mean +- std"],
        [
            row("tau ms", ss["tau_ms"], PAPER_TABLE1["tau_ms"]),
            row("kappa degC/mW", ss["kappa"], PAPER_TABLE1["kappa"], 3),
        ],
        "The sites this campaign treated beside the paper's Table 1",
    )


# --------------------------------------------------------------------------------------------------
# Table 2 and the worst cases

_T2_HEAD = ["shots (DONE/all)", "t_rise ms", "T_ratio %", "M %", "M_fit %"]
_WORST = (
    ("t_rise_ms", "t_rise (ms)", 1),
    ("t99_ms", "t99: 99 % of the rise (ms)", 1),
    ("t99_over_bound", "t99 / bound", 2),
    ("overshoot_pct", "M (%)", 2),
    ("m_fit_pct", "M_fit (%)", 2),
    ("peak_over_aim_c", "peak above the aim (degC)", 2),
    ("t_ratio_low_pct", "lowest T_ratio (%)", 2),
    ("t_ratio_high_pct", "highest T_ratio (%)", 2),
    ("peak_power_mw", "peak power (mW)", 1),
    ("true_peak_over_aim_c", "true peak above the aim (degC)", 2),
    ("true_t99_over_bound", "true t99 / bound", 2),
)


def _t2_row(name: str, st: stats.ConfigStats) -> list[str]:
    return [name, f"{st.done}/{st.shots}", *(str(st.table2[k]) for k in stats.TABLE2_METRICS)]


def _true_stats(shots: list[CampaignShot], limit: float) -> stats.ConfigStats | None:
    true = [replace(s, figures=s.true_figures) for s in shots if s.true_figures is not None]
    return stats.config_stats(true, limit) if true else None


def _partial_note(doc: Doc, st_by: dict[str, stats.ConfigStats]) -> None:
    partial = [
        f"{label}: {k} over {st.table2[k].n} of {st.done}"
        for label, st in st_by.items()
        for k in stats.TABLE2_METRICS
        if st.table2[k].n < st.done
    ]
    if partial:
        doc.p(
            "Not every DONE shot has every figure (a shot that never reached its aim has no t_rise nor T_ratio):"
            " " + "; ".join(partial) + "."
        )


def _table2(doc: Doc, camp: Campaign, st_by: dict[str, stats.ConfigStats], limits: dict[str, float]) -> None:
    doc.h(2, "4. Table 2, the worst cases and the power limit")
    ptab = stats.paper_table2()
    rows = [["paper (122 experiments)", "122", *(str(ptab[k]) for k in stats.TABLE2_METRICS)]]
    rows += [_t2_row(label, st) for label, st in st_by.items()]
    doc.table(
        ["", *_T2_HEAD],
        rows,
        "Table 2: mean +- std over the shots that ended DONE, measured temperature"
        " (what the engine saw, as in the paper's experiments), every aim",
    )
    _partial_note(doc, st_by)
    aims = sorted({s.aim_c for s in camp.shots})
    rows = []
    for label in st_by:
        for a in aims:
            sub = [s for s in camp.of(label) if s.aim_c == a]
            if sub:
                row = _t2_row(label, stats.config_stats(sub, limits[label]))
                rows.append([row[0], f"{a:g}", *row[1:]])
    doc.table(["", "aim degC", *_T2_HEAD], rows, "Table 2 per aim (the paper gives its figures over all aims only)")
    rows = []
    for label, st in st_by.items():
        shots = camp.of(label)
        done = [s for s in shots if s.outcome == "DONE"]
        t99 = stats._mean_std(s.figures.t99_ms for s in done)
        at_lim = sum(1 for s in shots if s.figures.time_at_limit_ms > 0)
        peak = max((s.figures.peak_power_mw for s in shots if math.isfinite(s.figures.peak_power_mw)), default=math.nan)
        rows.append(
            [
                label,
                str(t99),
                str(st.t99_over_bound),
                f"{at_lim}/{len(shots)}",
                _num(peak, 1),
                _num(limits[label], 1),
                str(st.above_limit) if st.above_limit == 0 else f"**{st.above_limit}**",
            ]
        )
    doc.table(
        ["", "t99 ms", "t99 / bound", "shots at P_lim", "peak power mW", "P_lim mW", "shots above P_lim (must be 0)"],
        rows,
        "The time to 99 % of the rise against the site's physical bound (P_lim from loop start on the true"
        " first-order site), and the power limit, DONE shots (the power columns: every shot)",
    )
    doc.h(3, "Worst case over sites and aims")
    for label, st in st_by.items():
        rows = []
        for key, name, prec in _WORST:
            w = st.worst.get(key)
            if w is None:
                continue
            if key.startswith("t_ratio") and w.value == 0.0:
                value = "never reached"
            else:
                value = _num(w.value, prec, "n/a") if math.isfinite(w.value) or math.isnan(w.value) else "never"
            rows.append([name, value, w.site or "-", _num(w.tau_ms, 2), _num(w.kappa_c_per_mw, 3), _num(w.aim_c, 0)])
        doc.table(
            ["", "worst", "site", "tau ms", "kappa degC/mW", "aim degC"],
            rows,
            f"{label}: the worst DONE shot of each figure (peak power: of every shot) and where it was",
        )
    rows = []
    for label, st in st_by.items():
        repeated = sum(1 for s in camp.of(label) if s.attempts > 1)
        rows.append(
            [
                label,
                str(st.shots),
                str(st.done),
                _fault_text(st.faults),
                f"{st.stall_repeats} ({_plural(repeated, 'shot')})",
                str(st.never_reached),
                str(st.above_limit) if not st.above_limit else f"**{st.above_limit}**",
            ]
        )
    doc.table(
        [
            "",
            "shots",
            "DONE",
            "faults (final outcome)",
            "host-stall repeats",
            "DONE, never reached the aim",
            "above P_lim",
        ],
        rows,
        "How the shots ended",
    )


# --------------------------------------------------------------------------------------------------
# figures


def _figure(**kw):
    """A figure on its own Agg canvas: no pyplot, no global backend, headless."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(layout="constrained", **kw)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    return path


def _colors(labels):
    cyc = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]
    return {lab: cyc[i % len(cyc)] for i, lab in enumerate(labels)}


def _nearest_picks(camp: Campaign) -> list[tuple[int, float, tuple]]:
    """Per Fig. 8 site: the treated site nearest in (tau, kappa) over the band's widths, at the nearest aim."""
    sites = {s.site_index: s.site for s in camp.shots}
    aims = sorted({s.aim_c for s in camp.shots})
    if not sites:
        return []
    tw = paper.TAU_BAND_MS[1] - paper.TAU_BAND_MS[0]
    kw = paper.KAPPA_BAND_C_PER_MW[1] - paper.KAPPA_BAND_C_PER_MW[0]
    picks = []
    for tau, kap, aim in paper.FIG8_SITES:
        i = min(sites, key=lambda j: ((sites[j].tau_ms - tau) / tw) ** 2 + ((sites[j].kappa_c_per_mw - kap) / kw) ** 2)
        a = min(aims, key=lambda x: abs(x - aim))
        if all((i, a) != (p[0], p[1]) for p in picks):
            picks.append((i, a, (tau, kap, aim)))
    return picks


def _plot_shot(ax_t, ax_p, s: CampaignShot, color: str, label: str, true_too: bool) -> bool:
    tr = s.trace
    if not tr or "t_ms" not in tr or len(tr["t_ms"]) == 0:
        return False
    t = np.asarray(tr["t_ms"], dtype=float)
    ax_t.plot(t, tr["temperature_c"], "-", lw=0.8, color=color, label=label)
    if true_too and s.true_temperature_c is not None and len(s.true_temperature_c) == len(t):
        ax_t.plot(t, s.true_temperature_c, "--", lw=1.2, color=color, alpha=0.9)
    ax_p.step(t, tr["power_mw"], where="post", lw=0.9, color=color)
    return True


def _true_legend(ax_t) -> None:
    ax_t.plot([], [], "--", color="gray", lw=1.2, label="true temperature")


def _fig_representative(camp: Campaign, out: Path, limits: dict, colors: dict) -> tuple[Path | None, str]:
    picks = _nearest_picks(camp)
    if not picks:
        return None, ""
    fig = _figure(figsize=(4.0 * len(picks) + 0.6, 6.2))
    axes = np.asarray(fig.subplots(2, len(picks), sharex=True, squeeze=False))
    true_too = any(s.true_temperature_c is not None for s in camp.shots)
    drew = False
    for col, (i, aim, (ptau, pkap, paim)) in enumerate(picks):
        ax_t, ax_p = axes[0, col], axes[1, col]
        site = None
        for label in camp.configs():
            s = next((x for x in camp.of(label) if x.site_index == i and x.aim_c == aim), None)
            if s is None:
                continue
            site = s.site
            drew |= _plot_shot(ax_t, ax_p, s, colors[label], label, true_too)
        ax_t.axhline(aim, ls=":", color="k", lw=1, label=f"aim {aim:g} °C")
        if true_too:
            _true_legend(ax_t)
        for lim in sorted(set(limits.values())):
            ax_p.axhline(lim, ls=":", color="tab:red", lw=1, label=f"P_lim {lim:g} mW")
        if site is not None:
            ax_t.set_title(
                f"{site.name}: τ {site.tau_ms:.1f} ms, κ {site.kappa_c_per_mw:.3f}, aim {aim:g} °C\n"
                f"(Fig. 8: τ {ptau:g}, κ {pkap:g}, aim {paim:g})",
                fontsize=9,
            )
        ax_p.set_xlabel("time from loop start (ms)")
        if col == 0:
            ax_t.set_ylabel("temperature (°C)")
            ax_p.set_ylabel("commanded power (mW)")
        ax_t.legend(fontsize=7, loc="lower right")
        ax_p.legend(fontsize=7, loc="upper right")
    if not drew:
        return None, ""
    path = _save(fig, out / "fig_representative.png")
    cap = (
        "Like the paper's Figs. 8 and 9: temperature (top; measured as the engine saw it"
        + (", the true site temperature dashed" if true_too else "")
        + ") and commanded power (bottom) of each"
        " config at the treated sites nearest to the paper's three Fig. 8 sites, at the nearest aim"
    )
    return path, cap


def _slow_at_limit(shots: list[CampaignShot], n: int = 3) -> list[CampaignShot]:
    """The n DONE shots commanded at the power limit that were slowest to 99 % of the rise (never: slowest)."""
    at = [s for s in shots if s.outcome == "DONE" and s.figures.time_at_limit_ms > 0]

    def key(s):
        v = s.figures.t99_ms
        return math.inf if math.isnan(v) else v

    return sorted(at, key=key, reverse=True)[:n]


def _fig_power_limit(camp: Campaign, out: Path, limits: dict) -> tuple[Path | None, str, dict]:
    chosen = {label: _slow_at_limit(camp.of(label)) for label in camp.configs()}
    counts = {
        label: sum(1 for s in camp.of(label) if s.outcome == "DONE" and s.figures.time_at_limit_ms > 0)
        for label in camp.configs()
    }
    labels = [lab for lab, v in chosen.items() if v]
    if not labels:
        return None, "", counts
    fig = _figure(figsize=(4.4 * len(labels) + 0.6, 6.2))
    axes = np.asarray(fig.subplots(2, len(labels), sharex=True, squeeze=False))
    cyc = ["tab:blue", "tab:orange", "tab:green"]
    true_too = any(s.true_temperature_c is not None for s in camp.shots)
    for col, label in enumerate(labels):
        ax_t, ax_p = axes[0, col], axes[1, col]
        for k, s in enumerate(chosen[label]):
            f = s.figures
            _plot_shot(
                ax_t,
                ax_p,
                s,
                cyc[k],
                f"{s.site.name} (τ {s.site.tau_ms:.1f}, κ {s.site.kappa_c_per_mw:.2f})"
                f" aim {s.aim_c:g}: t99 {_ms(f.t99_ms)}, bound {_ms(f.bound_ms)},"
                f" {f.time_at_limit_ms:g} ms at P_lim",
                true_too,
            )
            ax_t.axhline(s.aim_c, ls=":", color=cyc[k], lw=1)
            if math.isfinite(f.bound_ms):
                ax_t.axvline(f.bound_ms, ls="-.", color=cyc[k], lw=0.8)
        ax_p.axhline(limits[label], ls=":", color="tab:red", lw=1, label=f"P_lim {limits[label]:g} mW")
        if true_too:
            _true_legend(ax_t)
        ax_t.set_title(f"{label}: the slowest of {counts[label]} DONE shots that reach P_lim", fontsize=9)
        ax_t.legend(fontsize=6.5, loc="lower right")
        ax_p.legend(fontsize=7, loc="upper right")
        ax_p.set_xlabel("time from loop start (ms)")
        if col == 0:
            ax_t.set_ylabel("temperature (°C)")
            ax_p.set_ylabel("commanded power (mW)")
    slowest = [s.figures.t99_ms for v in chosen.values() for s in v if math.isfinite(s.figures.t99_ms)]
    xmax = None
    if slowest and len(slowest) == sum(len(v) for v in chosen.values()):
        xmax = max(40.0, 3.0 * max(slowest))  # the rise and the start of the hold
        axes[1, 0].set_xlim(-3, xmax)
    path = _save(fig, out / "fig_power_limit.png")
    cap = (
        "DONE shots that run at the power limit (time_at_limit_ms > 0), the three slowest to reach 99 % of the rise"
        " per config: temperature with the aim dotted and the site's physical bound dash-dotted (top), power"
        " with P_lim (bottom)" + (f"; the first {xmax:.0f} ms of each shot" if xmax else "")
    )
    return path, cap, counts


def _fig_t99(camp: Campaign, out: Path, colors: dict) -> tuple[Path | None, str]:
    fig = _figure(figsize=(11, 4.4))
    ax_s, ax_e = fig.subplots(1, 2)
    excluded, any_pts = [], False
    lo, hi = math.inf, 0.0
    for label in camp.configs():
        done = [s for s in camp.of(label) if s.outcome == "DONE"]
        pts = [
            (s.figures.bound_ms, s.figures.t99_ms)
            for s in done
            if math.isfinite(s.figures.bound_ms)
            and math.isfinite(s.figures.t99_ms)
            and s.figures.bound_ms > 0
            and s.figures.t99_ms > 0
        ]
        n_inf = sum(1 for s in done if not math.isfinite(s.figures.bound_ms))
        n_never = sum(1 for s in done if math.isnan(s.figures.t99_ms))
        if n_inf or n_never:
            excluded.append(f"{label}: {n_inf} with no finite bound (P_lim cannot reach 99 %), {n_never} never at 99 %")
        if not pts:
            continue
        any_pts = True
        b, t = np.array(pts).T
        lo, hi = min(lo, b.min(), t.min()), max(hi, b.max(), t.max())
        ax_s.plot(b, t, ".", ms=4, alpha=0.7, color=colors[label], label=f"{label} ({len(pts)})")
        r = np.sort(t / b)
        ax_e.step(
            r,
            np.arange(1, r.size + 1) / r.size,
            where="post",
            color=colors[label],
            label=f"{label}: median {np.median(r):.2f}, max {r.max():.2f}",
        )
    if not any_pts:
        return None, ""
    x = np.array([lo * 0.8, hi * 1.25])
    ax_s.plot(x, x, "-", color="k", lw=1, label="t99 = bound")
    ax_s.set_xscale("log")
    ax_s.set_yscale("log")
    ax_s.set_xlabel("physical bound: P_lim from loop start, 99 % of the rise (ms)")
    ax_s.set_ylabel("t99 of the shot, measured temperature (ms)")
    ax_s.legend(fontsize=8)
    ax_e.axvline(1.0, color="k", lw=1)
    ax_e.set_xscale("log")
    ax_e.set_xlabel("t99 / bound")
    ax_e.set_ylabel("fraction of DONE shots")
    ax_e.legend(fontsize=8)
    path = _save(fig, out / "fig_t99_bound.png")
    cap = (
        "Time to 99 % of the rise against the site's physical bound, per config, DONE shots: scatter with"
        " t99 = bound (left; no controller under P_lim is below it, up to the measurement noise) and the"
        " distribution of t99 / bound (right)"
    )
    if excluded:
        cap += "; not shown: " + "; ".join(excluded)
    return path, cap


def _fig_box(camp: Campaign, out: Path, colors: dict) -> tuple[Path | None, str]:
    ptab = stats.paper_table2()
    fig = _figure(figsize=(10, 4.2))
    axes = fig.subplots(1, 2)
    drew = False
    for ax, key, name in zip(axes, ("overshoot_pct", "t_rise_ms"), ("M (%)", "t_rise (ms)")):
        ax.errorbar([1], [ptab[key].mean], yerr=[ptab[key].std], fmt="s", color="k", capsize=6)
        ticks = ["paper\n(mean ± std)"]
        pos = 2
        for label in camp.configs():
            v = [getattr(s.figures, key) for s in camp.of(label) if s.outcome == "DONE"]
            v = [x for x in v if math.isfinite(x)]
            if not v:
                continue
            drew = True
            bp = ax.boxplot([v], positions=[pos], widths=0.5, patch_artist=True)
            for patch in bp["boxes"]:
                patch.set_facecolor(colors[label])
                patch.set_alpha(0.5)
            ticks.append(label)
            pos += 1
        ax.set_xticks(range(1, pos), ticks, fontsize=8)
        ax.set_xlim(0.4, pos - 0.4)
        ax.set_ylabel(name)
        ax.grid(axis="y", alpha=0.3)
    if not drew:
        return None, ""
    path = _save(fig, out / "fig_box.png")
    return path, (
        "M and t_rise per config (DONE shots, measured temperature; box: quartiles, whiskers 1.5 IQR)"
        " beside the paper's Table 2 mean +- std"
    )


def _fig_sites(camp: Campaign, out: Path, ident: Identification | None) -> tuple[Path | None, str]:
    from retherm.synthesis import UncertaintySet

    sites = {s.site_index: s.site for s in camp.shots}
    if not sites:
        return None, ""
    fig = _figure(figsize=(6.2, 4.4))
    ax = fig.subplots()
    px, py = UncertaintySet.paper().polygon()
    ax.fill(px, py, color="k", alpha=0.08, label="paper's band (Table 1, Eq. 4)")
    if ident is not None:
        ok = [m for m in ident.models if not m.flags and math.isfinite(m.tau_ms) and math.isfinite(m.kappa)]
        if ok:
            ax.plot(
                [m.tau_ms for m in ok],
                [m.kappa for m in ok],
                ".",
                ms=2.5,
                color="tab:gray",
                alpha=0.5,
                label=f"identified ({len(ok)})",
            )
    ax.plot(
        [s.tau_ms for s in sites.values()],
        [s.kappa_c_per_mw for s in sites.values()],
        "o",
        ms=4,
        color="tab:blue",
        label=f"treated sites ({len(sites)})",
    )
    ax.plot(
        [f[0] for f in paper.FIG8_SITES],
        [f[1] for f in paper.FIG8_SITES],
        "*",
        ms=11,
        color="tab:red",
        label="paper's Fig. 8 sites",
    )
    picks = _nearest_picks(camp)
    ax.plot(
        [sites[p[0]].tau_ms for p in picks],
        [sites[p[0]].kappa_c_per_mw for p in picks],
        "o",
        ms=9,
        mfc="none",
        color="tab:red",
        label="shown in the shot figure",
    )
    ax.set_xlabel("τ (ms)")
    ax.set_ylabel("κ (°C/mW)")
    ax.legend(fontsize=8)
    path = _save(fig, out / "fig_sites.png")
    return path, "The treated sites in the (tau, kappa) plane over the paper's band"


def _fig_identification(ident: Identification, camp: Campaign, out: Path) -> list[tuple[Path, str]]:
    from retherm.sysid.plots import plot_correlation
    from retherm.sysid.population import PAPER_TABLE1

    figs = []
    ok = [m for m in ident.models if not m.flags and math.isfinite(m.tau_ms) and math.isfinite(m.kappa)]
    if ok:
        sites = {s.site_index: s.site for s in camp.shots}
        fig = _figure(figsize=(10, 3.8))
        axes = fig.subplots(1, 2)
        for ax, vals, treated, key, name in (
            (axes[0], [m.tau_ms for m in ok], [s.tau_ms for s in sites.values()], "tau_ms", "τ (ms)"),
            (axes[1], [m.kappa for m in ok], [s.kappa_c_per_mw for s in sites.values()], "kappa", "κ (°C/mW)"),
        ):
            ax.hist(vals, bins=30, color="tab:blue", alpha=0.7, label=f"identified ({len(vals)})")
            p = PAPER_TABLE1[key]
            ax.axvspan(p[0], p[1], color="k", alpha=0.08, label="paper's Table 1 range")
            ax.axvline(p[2], color="k", ls="--", lw=1, label="paper's mean")
            if treated:
                ax.plot(treated, np.zeros(len(treated)), "|", ms=14, color="tab:red", label="treated sites")
            ax.set_xlabel(name)
            ax.set_ylabel("models")
            ax.legend(fontsize=7)
        figs.append(
            (
                _save(fig, out / "fig_population.png"),
                "The identified population (unflagged models): tau and kappa beside the paper's Table 1"
                " range, with the treated sites",
            )
        )
    figs.append(
        (
            plot_correlation(ident.models, ident.correlation, out / "fig_correlation.png"),
            "Like the paper's Fig. 5: kappa against tau of the identified models, the fitted line with its band"
            " and the paper's Eq. 4 (`retherm.sysid.plots.plot_correlation`)",
        )
    )
    return figs


# --------------------------------------------------------------------------------------------------
# the report


def build_report(campaign_dir: Path | str, models: Path | None = None) -> tuple[Doc, Campaign]:
    """Read the campaign, write the figures to ``<dir>/figures/`` and return the document."""
    cdir = Path(campaign_dir)
    camp = _load(cdir)
    meta = camp.meta
    notes: list[str] = []
    mpath = _models_path(meta, Path(models) if models is not None else None, cdir, notes)
    ident = load_identification(mpath) if mpath is not None else None
    files = [_find_config(e, cdir) for e in meta["configs"]]
    for cf in files:
        _read_config(cf)
    limits = {}
    for cf in files:
        lim = cf.entry.get("power_max_mw")
        if lim is None and cf.cfg is not None:
            lim = cf.cfg.limits.power_max_mw
        limits[cf.entry["label"]] = float(lim) if lim is not None else math.inf
    st_by = {label: stats.config_stats(camp.of(label), limits[label]) for label in camp.configs() if camp.of(label)}
    if meta.get("status") in ("failed", "interrupted"):
        notes.append(
            f"**The campaign stopped ({meta['status']}) after {len(camp.shots)} of"
            f" {meta.get('shots_planned', '?')} planned shots** ({meta.get('error')}): everything here is of the"
            " shots treated before it stopped."
        )
    empty = [label for label in camp.configs() if not camp.of(label)]
    if empty:
        notes.append(f"No shots of {', '.join(empty)} (the campaign stopped before them).")

    doc = Doc()
    sites = {s.site_index for s in camp.shots}
    aims = sorted({s.aim_c for s in camp.shots}) or list(meta.get("aims_c", []))
    mode = meta.get("mode", "?")
    mode_text = {
        "lcm": "over LCM with the real engine and plant processes (recorded by lcm-logger)",
        "sim": "simulated through the bindings (the engine's own code, simulated time)",
    }.get(mode, mode)
    n_done = sum(1 for s in camp.shots if s.outcome == "DONE")
    doc.h(1, f"Treatment campaign {cdir.resolve().name}")
    wall = meta.get("wall_s")
    source = meta.get("site_source", "?")
    source = {"paper band": "the paper's band (tau uniform over Table 1's range, kappa within Eq. 4's band)"}.get(
        source, source
    )
    doc.p(
        f"{len(camp.shots)} shots: {len(sites)} sites x {len(aims)} aims ({', '.join(f'{a:g}' for a in aims)} degC)"
        f" x {len(camp.configs())} configs ({', '.join(camp.configs())}), {mode_text}, on {meta.get('date', '?')}"
        f" in {_num(wall, 1)} s wall time. Sites from {source}; OA probe noise"
        f" {_g(meta.get('noise_c'))} degC per sample, {_g(meta.get('duration_ms'))} ms closed loop per shot from"
        f" {_g(meta.get('start_c'))} degC. {n_done} of {len(camp.shots)} shots ended DONE."
    )
    _rerun(doc, camp, files, cdir)
    _table1(doc, camp, ident)
    _controllers(doc, camp, files)
    if st_by:
        _table2(doc, camp, st_by, limits)
    else:
        doc.h(2, "4. Table 2, the worst cases and the power limit")
        doc.p("**The campaign has no shots.**")

    doc.h(2, "5. Figures")
    figdir = cdir / "figures"
    figdir.mkdir(exist_ok=True)
    colors = _colors(camp.configs())
    made: list[Path] = []

    def add(path, cap):
        if path is not None:
            made.append(path)
            doc.fig(path, cap)

    add(*_fig_representative(camp, figdir, limits, colors))
    p, cap, counts = _fig_power_limit(camp, figdir, limits)
    add(p, cap)
    none_at = [lab for lab, n in counts.items() if n == 0 and camp.of(lab)]
    if none_at:
        doc.p(f"No DONE shot of {', '.join(none_at)} ran at the power limit.")
    add(*_fig_sites(camp, figdir, ident))
    if ident is not None:
        for p, cap in _fig_identification(ident, camp, figdir):
            add(p, cap)
    add(*_fig_t99(camp, figdir, colors))
    add(*_fig_box(camp, figdir, colors))
    _log_identification(doc, camp, cdir, figdir, made, notes)
    for name in FIGURE_FILES:
        f = figdir / name
        if f.exists() and f not in made:
            f.unlink()
    _notes(doc, camp, st_by, limits, notes)
    return doc, camp


def _log_identification(doc: Doc, camp: Campaign, cdir: Path, figdir: Path, made: list, notes: list[str]) -> None:
    """Section 6: the campaign's own logs as identification data, against the sites it treated."""
    from retherm.campaign.log_identification import identify_campaign_logs
    from retherm.sysid.plots import plot_data, plot_validation

    doc.h(2, "6. Identification from the campaign's own logs")
    from retherm.campaign.lcm_runner import log_files

    labels = [lab for lab in camp.configs() if log_files(cdir, lab)]
    if camp.meta.get("mode") != "lcm" or not labels:
        doc.p(
            "A simulated campaign (or one without its lcm/ logs) has no engine logs to identify from;"
            " `benchmarks/bench_closed_loop_id.py` measures the same on simulated shots."
        )
        return
    try:
        ident = identify_campaign_logs(cdir, ("bj",), labels, keep=3)
    except Exception as exc:  # noqa: BLE001 - a damaged log must not cost the rest of the report
        doc.p(f"The logs could not be identified: {type(exc).__name__}: {exc}")
        notes.append(f"Identification from the logs failed: {exc}")
        return
    doc.p(
        "Every finished shot in `lcm/<config>/<site>.lcmlog` becomes a data set (`retherm.sysid.lcmlog`: the commanded"
        " power and the measured rise from loop start, each trace cross-checked against its AOM commands);"
        " a Box-Jenkins model (nb = 2, nk = 1, the paper's) of each is compared with the site the shot treated."
        " These are closed-loop data (docs/sysid.md). Rerun: `python -m retherm.campaign.log_identification"
        f" {cdir}` (all four structures)."
    )
    doc.ul([f"{lab}: {text}" for lab, text in ident.read_summary.items()])
    rows = [
        [
            r["config"],
            r["structure"].upper(),
            r["shots"],
            r["flagged"],
            _num(r["tau_median_abs_pct"]),
            _num(r["tau_p90_abs_pct"]),
            f"{r['tau_bias_pct']:+.2f}",
            _num(r["kappa_median_abs_pct"]),
            _num(r["kappa_p90_abs_pct"]),
            f"{r['kappa_bias_pct']:+.2f}",
        ]
        for r in ident.summary()
    ]
    doc.table(
        [
            "config",
            "structure",
            "shots",
            "flagged",
            "tau |err| median %",
            "p90 %",
            "bias %",
            "kappa |err| median %",
            "p90 %",
            "bias %",
        ],
        rows,
        "Identified tau and kappa of each shot against the true site (unflagged models; bias: median signed error)",
    )
    first = next((lab for lab in labels if ident.datasets.get(lab)), None)
    if first:
        p = plot_data(ident.datasets[first], figdir / "fig_log_data.png")
        made.append(p)
        doc.fig(p, f"Like the paper's Fig. 3: the data sets of {first}'s shots from its log (power, rise)")
    if ident.examples:
        pairs = [(ds, m) for _lab, ds, m in ident.examples[:3]]
        p = plot_validation(pairs, figdir / "fig_log_validation.png")
        made.append(p)
        doc.fig(p, "Like the paper's Fig. 4: measured rise and the BJ model's simulated output of the first shots")


def _rerun(doc: Doc, camp: Campaign, files: list[ConfigFile], cdir: Path) -> None:
    meta = camp.meta
    doc.h(2, "1. How to rerun")
    git = meta.get("git") or ""
    installed = str(meta.get("command", "")).startswith("retherm-campaign")
    if git:
        where = f"from the repository root at git revision `{git}` (`git checkout {git.removesuffix('-dirty')}`)"
    elif installed:
        version = (meta.get("versions") or {}).get("retherm", "?")
        where = f"with the retherm {version} wheel installed, in any directory"
    else:
        where = "from the repository root (the campaign was not run from a git checkout)"
    doc.p(f"The command, {where}; the `--out` directory must not hold a campaign yet, so give a new one:")
    doc.pre(meta.get("command", "(campaign.json records no command)"))
    items = []
    if git.endswith("-dirty"):
        items.append(
            "**The checkout had uncommitted changes** when the campaign ran: the revision alone does not"
            " reproduce it; the configs' sha256 below identify the configs it ran."
        )
    seed_rule = {
        "sim": "probe seed of a shot = seed x 1000003 + 1000 x site index + aim index + 1",
        "lcm": "plant seed of a site = seed x 1000 + site index + 1",
    }.get(meta.get("mode"), "")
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
    doc.ul(items)
    doc.table(
        ["config", "file", "sha256", "the file now"],
        [
            [
                cf.entry["label"],
                f"`{_rel_repo(cf.entry.get('path', '?'))}`",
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


def _notes(doc: Doc, camp: Campaign, st_by: dict, limits: dict, notes: list[str]) -> None:
    meta = camp.meta
    doc.h(2, "7. Notes")
    items = list(notes)
    n_fault = sum(1 for s in camp.shots if s.outcome != "DONE")
    items.append(
        f"{_plural(n_fault, 'shot')} did not end DONE (listed below with their reasons)."
        if n_fault
        else "Every shot ended DONE."
    )
    repeats = sum(s.attempts - 1 for s in camp.shots)
    rep = [s for s in camp.shots if s.attempts > 1]
    if meta.get("mode") == "lcm" or repeats:
        told = all(s.stall_faults for s in rep)
        items.append(
            f"Host stalls: {_plural(repeats, 'attempt')} stopped by a host stall (the probe silent beyond the"
            " OA timeout, or the loop late: the engine rightly turned the laser off) and repeated after a"
            " RESET; a shot's figures are of its last attempt."
            + (
                " Their reasons are listed below."
                if rep and told
                else ""
                if told
                else " shots.csv of this campaign keeps the number of attempts, not the reasons of the repeated"
                " ones (those are in the lcm-logger recordings)."
            )
        )
    for label, st in st_by.items():
        nan_cols = {
            k: sum(1 for s in camp.of(label) if s.outcome == "DONE" and math.isnan(getattr(s.figures, k)))
            for k in ("t_rise_ms", "t99_ms", "t_ratio_pct", "t99_over_bound")
        }
        nan_cols = {k: v for k, v in nan_cols.items() if v}
        if nan_cols:
            items.append(
                f"{label}: DONE shots with undefined figures (NaN): "
                + ", ".join(f"{k} {v}" for k, v in nan_cols.items())
                + " (t_rise, t99, T_ratio: never reached; t99 / bound: P_lim cannot reach 99 % of the rise"
                " on that site, so the bound is infinite, or t99 never reached)."
            )
        if st.never_reached:
            items.append(
                f"{label}: **{st.never_reached} DONE shots never reached the aim**; they count as the"
                " worst t_rise (never) and are left out of Table 2's means."
            )
        if st.above_limit:
            items.append(f"{label}: **{st.above_limit} shots commanded more than P_lim = {limits[label]:g} mW.**")
    if meta.get("mode") == "sim":
        for label in st_by:
            miss = [
                s
                for s in camp.of(label)
                if s.outcome == "DONE" and s.true_figures is not None and math.isnan(s.true_figures.t99_ms)
            ]
            if not miss:
                continue
            where = []
            for s in miss[:5]:
                tail = "?"
                if s.true_temperature_c is not None and len(s.true_temperature_c) >= 50:
                    tail = (
                        f"true {float(np.mean(s.true_temperature_c[-50:])):.2f},"
                        f" measured {float(np.mean(s.trace['temperature_c'][-50:])):.2f} degC"
                    )
                where.append(f"{s.site.name} aim {s.aim_c:g} ({tail} over the last 50 ms)")
            items.append(
                f"{label}: in {len(miss)} DONE shots the **true** temperature never covered 99 % of the"
                " rise although the measured one did: "
                + "; ".join(where)
                + (" ..." if len(miss) > 5 else "")
                + ". The engine holds the measured temperature at the"
                " aim; where the measurement is off (e.g. the calibration from noisy OA samples) the true"
                " temperature settles off the aim. Such shots count as never in the worst true t99 / bound."
            )
    noise = meta.get("noise_c")
    items.append(
        f"M (and the peak temperature) of a measured trace includes the probe's noise peaks (noise"
        f" {_g(noise)} degC per OA sample, averaged over the engine's window): the noise biases it upwards"
        + (" (compare the true-temperature Table 2 below)" if meta.get("mode") == "sim" else "")
        + ". M_fit, the overshoot of the paper's 7th-order polynomial fit, is less sensitive to it."
        " M is relative to the absolute aim temperature, as in the paper."
    )
    items.append(
        "t99 is the first time the temperature covers 99 % of the rise from the start temperature to the"
        " aim; its bound is the time P_lim applied from loop start takes to do so on the site's true"
        " first-order response (kappa P (1 - exp(-t / tau))): no controller under the limit is faster, but a"
        " measured t99 can be below it by the noise."
    )
    items.append(
        "The paper's Table 2 is of 122 ex vivo experiments; the campaign's sites are "
        + (
            "simulated first-order sites"
            if meta.get("mode") == "sim"
            else "the plant process's simulated first-order sites (over LCM)"
        )
        + ": the comparison is of the controllers, not of the tissue."
    )
    doc.ul(items)
    if meta.get("mode") == "sim":
        true = {lab: t for lab in st_by if (t := _true_stats(camp.of(lab), limits[lab])) is not None}
        if true:
            doc.table(
                ["true temperature", *_T2_HEAD],
                [_t2_row(lab, t) for lab, t in true.items()],
                "--sim: Table 2 of the true site temperature (no probe noise), for comparison with the measured"
                " one of section 4",
            )
            _partial_note(doc, true)
    bad = [s for s in camp.shots if s.outcome != "DONE"]
    if bad:
        doc.table(
            ["config", "site", "tau ms", "kappa", "aim degC", "outcome", "fault", "reason", "attempts"],
            [
                [
                    s.config,
                    s.site.name,
                    _num(s.site.tau_ms),
                    _num(s.site.kappa_c_per_mw, 3),
                    f"{s.aim_c:g}",
                    s.outcome,
                    s.fault,
                    s.reason or "-",
                    str(s.attempts),
                ]
                for s in bad[:MAX_LISTED]
            ],
            "Shots that did not end DONE"
            + (f" (the first {MAX_LISTED} of {len(bad)})" if len(bad) > MAX_LISTED else ""),
        )
    if rep:
        doc.table(
            ["config", "site", "aim degC", "attempts", "final outcome", "why the attempts were repeated"],
            [
                [
                    s.config,
                    s.site.name,
                    f"{s.aim_c:g}",
                    str(s.attempts),
                    s.outcome,
                    "; ".join(s.stall_faults) or "not recorded",
                ]
                for s in rep[:MAX_LISTED]
            ],
            "Shots repeated after host stalls"
            + (f" (the first {MAX_LISTED} of {len(rep)})" if len(rep) > MAX_LISTED else ""),
        )
    eng = meta.get("engine") or {}
    if eng:
        doc.table(
            [
                "engine loop",
                "cycles",
                "latency p50 us",
                "p99 us",
                "max us",
                "missed periods",
                "host stalls (> 1 ms)",
                "dead time mean / p99 us",
                "real-time",
                "OA samples",
                "OA lost",
            ],
            [
                [
                    label,
                    str(e.get("cycles", "?")),
                    _num(e.get("latency_p50_us"), 1),
                    _num(e.get("latency_p99_us"), 1),
                    _num(e.get("latency_max_us"), 1),
                    str(e.get("missed_periods", "?")),
                    f"{e.get('host_stalls', '?')} ({e.get('host_stalls_over_1ms', '?')})",
                    f"{_num(e.get('dead_time_mean_us', '?'), 0)} / {_num(e.get('dead_time_p99_us', '?'), 0)}",
                    "yes" if e.get("realtime") else "no",
                    str(e.get("oa_samples", "?")),
                    str(e.get("oa_lost", "?")),
                ]
                for label, e in eng.items()
            ],
            "Over LCM: each config's engines (one per site; the configs interleaved site by site, so that a burst of"
            " host stalls falls on all of them alike): counts summed, latencies the worst of the sites; host stalls"
            " = the wake-ups over 0.5 ms late (or missed periods) its engines reported",
        )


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
    write_text_atomically(page, render_html(doc, f"Treatment campaign {cdir.resolve().name}"))
    return md, page


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="report",
        description=__doc__.split("\n\n")[0],
        epilog="Exit status: 0 the report was written, 2 bad input.",
    )
    ap.add_argument("dir", type=Path, help="campaign directory (tools/campaign.py --out)")
    ap.add_argument(
        "--models",
        type=Path,
        default=None,
        help="models file of tools/identify.py for Table 1 (default: the campaign's own, if any)",
    )
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        md, page = write_report(args.dir, args.models)
    except (CampaignFormatError, ReportInputError) as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. DIR/figures a file, DIR/report.md a directory, a read-only DIR
        print(f"report: cannot write the report in {args.dir}: {exc}", file=sys.stderr)
        return 2
    print(f"report: {md}\n        {page} ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
