"""Section 3: the control law of each config and its settings, with gamma and the margins over the paper's band
(from the config's ``[provenance]``, or computed here for a PID config without one)."""

from __future__ import annotations

import math
import time

from .fmt import num, paper_band_text, rel_repo, sig, sig_list
from .inputs import ConfigFile
from .render import Doc

#: grids of the robustness figures computed for a PID config without [provenance]
ROBUST_GRID = {"worst_case": (60, 9, 4), "robust_stability_n_tau": 400, "margins": (25, 5)}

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
#: the robustness figures of a PID config: (key in [provenance] or _pid_robustness, row)
_ROBUSTNESS_ROWS = (
    ("robustly_stable", "robustly stable"),
    ("kappa_gain_margin", "kappa gain margin"),
    ("phase_margin_deg", "phase margin (deg)"),
    ("delay_margin_ms", "delay margin (ms)"),
    ("ms", "Ms = max ||S||"),
)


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


class _Rows:
    """The table's cells: a row per setting, a column per config ("-" where a config has none)."""

    def __init__(self, n_configs: int):
        self.n = n_configs
        self.cells: dict[str, list[str]] = {}

    def put(self, name: str, i: int, value: str) -> None:
        assert name in _CONTROLLER_ROWS, name
        self.cells.setdefault(name, ["-"] * self.n)[i] = value

    def table(self) -> list[list[str]]:
        return [[name, *self.cells[name]] for name in _CONTROLLER_ROWS if name in self.cells]


def _pid_rows(rows: _Rows, i: int, entry: dict, cfg, kind: str) -> None:
    """The PID settings (a model-based config's fallback), the prefilter and the power limit of the file."""
    fallback = "" if kind == "Pid" else " (fallback)"
    pid = cfg.pid
    rows.put("Kp (mW/degC)", i, sig(pid.kp_mw_per_c) + fallback)
    rows.put("Ti (ms)", i, sig(pid.ti_s * 1e3) + fallback)
    rows.put("Td (ms)", i, sig(pid.td_s * 1e3) + fallback)
    rows.put(
        "PID forms",
        i,
        f"{_enum_name(pid.integrator)} integrator, {_enum_name(pid.derivative)} derivative,"
        f" anti-windup {_enum_name(pid.anti_windup)}",
    )
    num_, den = list(cfg.prefilter.num), list(cfg.prefilter.den)
    if num_ and sum(den):
        dc = sig(sum(num_) / sum(den), 4)
        rows.put("prefilter W_R(z)", i, f"num {sig_list(num_, 4)}, den {sig_list(den)} (DC gain {dc})")
    else:
        rows.put("prefilter W_R(z)", i, "none")
    if not math.isclose(cfg.limits.power_max_mw, float(entry.get("power_max_mw", math.nan))):
        rows.put(
            "power limit P_lim (mW)",
            i,
            f"{num(entry.get('power_max_mw'), 1)} (campaign.json), {num(cfg.limits.power_max_mw, 1)} (the file)",
        )


def _model_based_rows(rows: _Rows, i: int, mb, prov: dict) -> None:
    rows.put(
        "model-based candidate set",
        i,
        f"tau [{sig(mb.tau_min_ms, 4)}, {sig(mb.tau_max_ms, 4)}] ms, kappa [{sig(mb.kappa_min_c_per_mw, 3)},"
        f" {sig(mb.kappa_max_c_per_mw, 3)}] degC/mW, kappa = {sig(mb.slope_c_per_mw_s, 4)} tau_s +"
        f" {sig(mb.intercept_c_per_mw, 3)} +- {sig(mb.band_c_per_mw, 3)}, widened by"
        f" {sig(mb.margin_rel * 100, 3)} %, {mb.n_tau} candidates",
    )
    rows.put(
        "model-based estimator",
        i,
        f"noise {sig(mb.noise_c, 3)} degC (max {sig(mb.noise_max_c, 3)}), memory {sig(mb.memory_ms, 3)} ms,"
        f" prior weight {sig(mb.prior_weight, 3)}, plausibility {sig(mb.plausibility, 3)}, trim"
        f" {sig(mb.trim_time_ms, 3)} ms, overshoot margin {sig(mb.overshoot_margin_rel * 100, 3)} % +"
        f" {sig(mb.overshoot_margin_c, 3)} degC",
    )
    rows.put(
        "gamma (worst case over the band)", i, "not defined for the model-based law (nonlinear, it adapts per shot)"
    )
    design = [
        f"{k} {sig_list(v, 4) if isinstance(v, list) else sig(v, 4)}"
        for k, v in prov.items()
        if k.startswith("worst_") or k in ("t_ratio_after_t99_pct", "fallbacks", "faults", "shots")
    ]
    if design:
        rows.put("design figures ([provenance])", i, ", ".join(design))


def _robustness_rows(rows: _Rows, i: int, r: dict) -> None:
    """gamma, the worst plant and the margins of a PID config, from [provenance] or computed."""
    rows.put("gamma (worst case over the band)", i, sig(r["gamma"], 5))
    if "gamma_paper_pid" in r:
        rows.put("gamma of the paper's PID", i, sig(r["gamma_paper_pid"], 5))
    if "worst_plant_tau_ms" in r:
        rows.put(
            "worst plant tau / kappa",
            i,
            f"{sig(r['worst_plant_tau_ms'], 4)} ms / {sig(r.get('worst_plant_kappa'), 3)} degC/mW",
        )
    for k, name in _ROBUSTNESS_ROWS:
        if k in r:
            v = r[k]
            rows.put(name, i, ("yes" if v else "**NO**") if isinstance(v, bool) else sig(v, 4))


def _provenance_row(rows: _Rows, i: int, prov: dict, kind: str) -> None:
    if prov:
        src = ", ".join(f"{k} {prov[k]}" for k in ("tool", "date", "objective") if k in prov)
        band = prov.get("uncertainty_source", "")
        rows.put(
            "figures from",
            i,
            f"the config's [provenance] ({src}; band: {band})" if band else f"the config's [provenance] ({src})",
        )
    elif kind == "Pid":
        rows.put("figures from", i, "computed for this report over the paper's band (no [provenance] in the file)")


class _Robustness:
    """gamma and the margins of the PID configs without [provenance], each distinct PID computed once."""

    def __init__(self):
        self.by_pid: dict[tuple, dict] = {}
        self.computed_for: list[tuple[str, float]] = []  # (config, seconds)

    def of(self, label: str, cfg) -> dict:
        from retherm.synthesis.configio import read_pid

        p = read_pid(cfg)
        key = (p.kp_mw_per_c, p.ti_s, p.td_s, p.ts_s, p.integrator)
        if key not in self.by_pid:
            self.by_pid[key] = _pid_robustness(p)
        r = self.by_pid[key]
        self.computed_for.append((label, r["seconds"]))
        return r


def _config_rows(rows: _Rows, i: int, cf: ConfigFile, robustness: _Robustness) -> None:
    """Column i of the table: config file cf."""
    e = cf.entry
    rows.put("file", i, f"`{rel_repo(e.get('path', '?'))}` ({cf.status})")
    rows.put("type", i, str(e.get("controller", "?")))
    rows.put("power limit P_lim (mW)", i, num(e.get("power_max_mw"), 1))
    if cf.cfg is None:
        rows.put("settings", i, "not shown: no file with the recorded sha256")
        return
    cfg = cf.cfg
    prov = cf.toml.get("provenance") if isinstance(cf.toml.get("provenance"), dict) else {}
    kind = _enum_name(cfg.controller_type)
    if kind != e.get("controller"):
        rows.put("type", i, f"{e.get('controller', '?')} (campaign.json), {kind} (the file)")
    _pid_rows(rows, i, e, cfg, kind)
    if kind == "ModelBased":
        _model_based_rows(rows, i, cfg.model_based, prov)
    else:
        _robustness_rows(rows, i, prov if "gamma" in prov else robustness.of(e["label"], cfg))
    _provenance_row(rows, i, prov, kind)


def _computed_note(doc: Doc, computed_for: list[tuple[str, float]]) -> None:
    wc = ROBUST_GRID["worst_case"]
    doc.p(
        f"gamma and the margins of {', '.join(lab for lab, _ in computed_for)} were computed here with"
        f" `retherm.synthesis` over the paper's band (Table 1 and Eq. 4: {paper_band_text()}), paper weights,"
        f" d channel, output disturbance: gamma by a batched search on a {wc[0]} x {wc[1]} (log tau x band offset)"
        f" grid, the {wc[2]} highest points refined by L-BFGS-B, and SLICOT ab13dd at the worst plant;"
        f" robust stability exact per tau (critical gains) on {ROBUST_GRID['robust_stability_n_tau']} tau;"
        f" phase and delay margins and Ms on a {ROBUST_GRID['margins'][0]} x {ROBUST_GRID['margins'][1]}"
        f" grid ({sum(sec for _, sec in computed_for):.1f} s in all), as tools/synth.py verifies a design"
        " (`retherm.synthesis.report.evaluate_design`, without its closed-loop shots)."
    )


def controllers_section(doc: Doc, files: list[ConfigFile]) -> None:
    doc.h(2, "3. The controllers")
    rows = _Rows(len(files))
    robustness = _Robustness()
    for i, cf in enumerate(files):
        _config_rows(rows, i, cf, robustness)
    doc.table(
        ["", *(cf.entry["label"] for cf in files)],
        rows.table(),
        "Per config: the control law and its settings as the engine loads them from the file with the sha256"
        " recorded in campaign.json",
        numeric=False,
    )
    if robustness.computed_for:
        _computed_note(doc, robustness.computed_for)
