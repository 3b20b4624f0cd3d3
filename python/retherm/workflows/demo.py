"""The main job: identify, synthesise, and treat, end to end.

1. The paper's PID, engine and plant as two processes over LCM (udpm, ttl=0),
   on the paper's three simulated sites (Fig. 8) and on the two sites where
   it is worst over the band; metrics beside the bindings simulation and the
   paper's figures.
2. Identification: 528 synthetic data sets after the paper's protocol
   (tools/gen_data.py), Box-Jenkins on each (tools/identify.py): Table 1 and
   the kappa-tau correlation beside the paper's.
3. Synthesis: the robust H-infinity PID over the identified band
   (tools/synth.py), checked by the engine's own loader (--check).
4. The same shots over LCM with the synthesised controller, with the
   time-domain design shipped in config/controller_time.toml and with the
   model-based controller of config/model_based.toml (docs/model_based.md),
   and the worst cases of all four over the whole band (simulated through the
   engine code), with the time to 99 % of the rise against each site's bound.
5. A treatment campaign over LCM (tools/campaign.py): 20 sites drawn from the
   identified population x 5 aims, with the paper's PID, the synthesised
   H-infinity PID and the model-based controller side by side, OA noise
   0.5 degC, recorded with lcm-logger; Table 2 and the worst cases beside the
   paper's, and the report (reports/<date-time>/report.md and report.html).

``retherm-demo`` (``make demo`` runs it as ``tools/demo.py``). Writes traces (CSV), figures (PNG) and the
configs to --out (default out/demo).
Exit status: 0 every stage ran and every shot ended DONE or, after repeated
attempts, in a fault that host stalls cause (reported as notes); 1 a stage
failed or a shot ended in any other fault; 2 bad usage.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import retherm  # noqa: E402
from retherm import configs, paper  # noqa: E402
from retherm.campaign.figures import physical_bound_ms  # noqa: E402
from retherm.locations import output_root  # noqa: E402
from retherm.metrics import ShotMetrics, shot_metrics  # noqa: E402
from retherm.paper import REPRODUCTION_PID  # noqa: E402
from retherm.processes import ProcessGroup, executable  # noqa: E402
from retherm.simulation import PAPER_CASES, simulate_shot  # noqa: E402
from retherm.synthesis import UncertaintySet  # noqa: E402
from retherm.trace_io import write_trace_csv  # noqa: E402
from retherm.transport import (  # noqa: E402
    DEFAULT_LCM_URL,
    EngineClient,
    TransportError,
    check_lcm_url,
    free_lcm_url,
    is_host_stall_fault,
    shot_with_repeats,
)

# Paper, Table 2 (experiments, mean over all aims).
PAPER_TABLE2 = {k: mean for k, (mean, _std) in paper.TABLE2.items()}
# The independent reproduction of the paper's PID (noise-free, true temperature): rise ms, M %, T_ratio %.
REFERENCE = REPRODUCTION_PID
# Faults that a host stall of this VM can cause (the probe or the loop late); the
# demo repeats such a shot up to ATTEMPTS times and reports it, any other fault ends it.
ATTEMPTS = 6
# The paper's three sites, then where the paper's PID is slowest and where it overshoots most
# (the independent reproduction, retherm.paper).
SITES = (
    *PAPER_CASES,
    (*paper.REPRODUCTION_WORST_RISE[1], 50.0),
    paper.REPRODUCTION_WORST_OVERSHOOT[1],
)


def fmt(v: float, w: int = 7, p: int = 2) -> str:
    return f"{v:{w}.{p}f}" if math.isfinite(v) else " " * (w - 3) + "n/a"


def stage(n: int, text: str) -> None:
    print(f"\n=== {n}/5  {text}", flush=True)


def run_tool(module: str, argv: list, what: str) -> subprocess.CompletedProcess:
    """``python -m module argv...`` (the tool of tools/ that wraps it), its output captured."""
    r = subprocess.run([sys.executable, "-m", module, *map(str, argv)], capture_output=True, text=True)
    if r.returncode != 0:
        print(r.stdout + r.stderr, file=sys.stderr)
        raise RuntimeError(f"{what} failed with status {r.returncode}")
    return r


def shots_over_lcm(config_path: Path, url: str, duration_ms: float, out: Path, label: str, notes: list):
    """One engine with `config_path`; a plant per site; one shot per site."""
    rows = []
    with ProcessGroup(out / "logs" / label) as group, EngineClient(url) as client:
        group.start_engine(config_path, url)
        client.wait_for_status(5.0)
        for i, (tau, kappa, aim) in enumerate(SITES):
            plant = group.start_plant(tau, kappa, url, seed=i + 1, name=f"plant{i + 1}")
            time.sleep(0.2)  # the probe is firing
            # A host stall silenced the probe (or the loop) for longer than the config allows and the
            # engine rightly stopped the shot with the laser off: say so, let the site cool, treat it again.
            results = shot_with_repeats(client, aim, duration_ms, 100 * (i + 1), ATTEMPTS, cool_s=0.6, timeout_s=5.0)
            client.reset()
            for attempt, stalled in enumerate(results[:-1]):
                notes.append(
                    f"{label}, site {i + 1} ({tau} ms, {kappa}, {aim:.0f} degC), attempt {attempt + 1}:"
                    f" FAULT ({stalled.reason})"
                )
            res = results[-1]
            group.stop(plant)
            if res.outcome != "DONE" and not is_host_stall_fault(res):
                raise RuntimeError(f"{label}: shot at site {i + 1} ended {res.outcome}: {res.reason}")
            write_trace_csv(out / f"shot_{label}_site{i + 1}.csv", res.trace)
            try:
                m = shot_metrics(res.trace["t_ms"], res.trace["temperature_c"], aim)
            except ValueError:  # faulted before the loop started
                m = ShotMetrics(*([math.nan] * 5))
            rows.append((res, m))
        status = client.wait_for_status(2.0)
    return rows, status


@dataclass
class BandWorst:
    """Worst cases of one design over the paper's band (true temperature, engine code, noise-free)."""

    rise: float  # worst t_rise, ms (shots that reach the aim)
    never: int  # shots that never reach the aim
    overshoot: float  # worst M, %
    ratio: tuple[float, float]  # T_ratio range, %
    faults: int
    shots: int
    peak_power: float  # mW
    t99: float  # worst time to 99 % of the rise, ms
    over_c: float  # worst peak over the aim, degC
    t99_all: np.ndarray  # per shot
    bound: np.ndarray  # per shot: the 120 mW bound on the time to 99 %, ms


def band_worst(config, n_tau: int = 41, n_kappa: int = 7, aims=(30.0, 40.0, 50.0), duration_ms: float = 200.0):
    """Worst rise and M over the paper's band (true temperature), via the engine code."""
    grid_tau, grid_kappa = UncertaintySet.paper().grid(n_tau, n_kappa, log_tau=False)
    taus = np.repeat(grid_tau, len(aims)).tolist()
    kappas = np.repeat(grid_kappa, len(aims)).tolist()
    aim_list = list(aims) * len(grid_tau)
    r = retherm.SimulateShotMetrics(config, taus, kappas, aim_list, duration_ms)
    cols = list(retherm.SHOT_METRICS_COLUMNS)
    rise = r[:, cols.index("true_t_rise_ms")]
    m = r[:, cols.index("true_overshoot_pct")]
    ratio = r[:, cols.index("true_t_ratio_pct")]
    never = int(np.sum(~np.isfinite(rise)))
    # Time to 99 % of the rise and the peak over the aim, same shots (noise-free).
    b = retherm.SimulateShotBatch(config, taus, kappas, aim_list, [1] * len(taus), 0.0, duration_ms)
    bcols = list(retherm.SHOT_BATCH_COLUMNS)
    t99 = b[:, bcols.index("t99_ms")]
    limit = config.limits.power_max_mw
    start_c = config.calibration.start_temperature_c
    bound = np.array([physical_bound_ms(t, k, a - start_c, limit) for t, k, a in zip(taus, kappas, aim_list)])
    return BandWorst(
        rise=np.nanmax(rise),
        never=never,
        overshoot=np.max(m),
        ratio=(np.nanmin(ratio), np.nanmax(ratio)),
        faults=int(np.sum(r[:, cols.index("fault")] != 0)),
        shots=len(taus),
        peak_power=np.max(r[:, cols.index("peak_power_mw")]),
        t99=np.max(t99),
        over_c=np.max(b[:, bcols.index("peak_over_c")]),
        t99_all=t99,
        bound=bound,
    )


def print_shots(label: str, rows, sims=None) -> None:
    print(f"{label}")
    print(
        f"  {'site':>3} {'tau':>6} {'kappa':>6} {'aim':>4} | over LCM: {'rise':>7} {'M %':>6} {'Mfit %':>6}"
        f" {'Tr %':>7} {'Pmax':>6} |" + (" sim: rise*   M* %  | ref. rise*   M*" if sims else "")
    )
    for i, ((tau, kappa, aim), (res, m)) in enumerate(zip(SITES, rows)):
        flag = "  " if res.outcome == "DONE" else "F!"
        line = (
            f"  {i + 1:>3} {tau:6.2f} {kappa:6.3f} {aim:4.0f} |        {flag} {fmt(res.t_rise_ms)}"
            f" {fmt(res.overshoot_pct, 6)} {fmt(m.m_fit_pct, 6)} {fmt(res.t_ratio_pct)}"
            f" {fmt(res.peak_power_mw, 6, 1)} |"
        )
        if sims:
            tm = sims[i].true_metrics
            f = REFERENCE.get(aim) if i < 3 else None
            line += f"      {fmt(tm.t_rise_ms)} {fmt(tm.overshoot_pct, 6)} |"
            if f:
                line += f" {f[0]:7.1f} {f[1]:5.1f}"
        print(line)
    done = [(r, m) for r, m in rows[: len(PAPER_CASES)] if r.outcome == "DONE"]
    if any(r.outcome != "DONE" for r, _ in rows):
        print(
            f"  F! = every one of {ATTEMPTS} attempts faulted on a host stall (see the notes): the engine stopped the"
            " shot with the laser off, as it must; the row shows the last attempt"
        )
    if not done:
        return
    n = len(done)
    mean = [sum(v) / n for v in zip(*[(r.t_rise_ms, r.overshoot_pct, m.m_fit_pct, r.t_ratio_pct) for r, m in done])]
    p = PAPER_TABLE2
    print(
        f"  mean of sites 1-3 ({n} DONE)     {fmt(mean[0])} {fmt(mean[1], 6)} {fmt(mean[2], 6)} {fmt(mean[3])}"
        f"   (paper, Table 2, 122 experiments: {p['t_rise_ms']} ms, {p['overshoot_pct']} %,"
        f" {p['m_fit_pct']} %, {p['t_ratio_pct']} %)"
    )


@dataclass
class Run:
    """What the stages made: the configs, the shots over LCM per design, the band's worst cases."""

    out: Path
    lcm_url: str
    paper_path: Path
    paper_cfg: object  # retherm.EngineConfig
    notes: list[str] = field(default_factory=list)
    rows: dict[str, list] = field(default_factory=dict)  # design -> (ShotOutcome, ShotMetrics) per site
    models: Path | None = None
    hinf_path: Path | None = None
    time_path: Path | None = None
    mb_path: Path | None = None
    worst: list[tuple[str, BandWorst]] = field(default_factory=list)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(output_root() / "out" / "demo"), help="output directory (default out/demo)")
    ap.add_argument("--duration-ms", type=float, default=200.0, help="closed-loop time per shot (default 200)")
    ap.add_argument("--sets", type=int, default=528, help="synthetic data sets to identify (default 528)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the synthetic data sets (default 1)")
    ap.add_argument(
        "--time-config",
        default=None,
        help="time-domain design to compare (default: the shipped config/controller_time.toml)",
    )
    ap.add_argument("--campaign-sites", type=int, default=20, help="sites of the final campaign (default 20; 0: none)")
    ap.add_argument(
        "--report-dir", default=None, help="where the campaign and its report go (default reports/<date-time>)"
    )
    ap.add_argument(
        "--lcm-url",
        default=None,
        help="LCM URL (default: a random port on 239.255.76.67 with ttl=0, so that the demo never meets"
        f" an engine a user runs on {DEFAULT_LCM_URL})",
    )
    return ap


def stage_paper(args, run: Run) -> None:
    stage(1, "the paper's PID over LCM (engine and plant processes, udpm ttl=0)")
    rows, status = shots_over_lcm(run.paper_path, run.lcm_url, args.duration_ms, run.out, "paper", run.notes)
    run.rows["paper PID"] = rows
    sims = [simulate_shot(run.paper_cfg, tau, kappa, aim, args.duration_ms) for tau, kappa, aim in SITES]
    print_shots("paper's PID (config/paper_pid.toml); * = true site temperature, lock-step simulation", rows, sims)
    print(
        f"  engine loop: {status.cycles} cycles, wake-up latency p50 {status.latency_p50_us:.0f} us,"
        f" p99 {status.latency_p99_us:.0f} us, max {status.latency_max_us:.0f} us, {status.overruns} missed"
        f" periods, real-time {'yes' if status.realtime else 'NO'}; OA samples {status.oa_samples},"
        f" lost {status.oa_lost}"
    )


def stage_identification(args, run: Run) -> None:
    stage(2, f"identification: {args.sets} synthetic data sets, Box-Jenkins on each")
    data = run.out / "data"
    gen = ["--sets", args.sets, "--seed", args.seed, "--out", data, "--replace"]  # a rerun replaces the sets whole
    run_tool("retherm.cli.gen_data", gen, "gen_data.py")
    run.models = run.out / "models.json"
    r = run_tool(
        "retherm.sysid.cli",
        [data, "--out", run.models, "--select", "bj", "--plots", run.out / "sysid", "--no-progress"],
        "identify.py",
    )
    print("\n".join(line for line in r.stdout.splitlines() if line.strip()))


def stage_synthesis(run: Run) -> bool:
    """The H-infinity PID over the identified band; False if the engine's loader refuses it."""
    stage(3, "robust H-infinity PID synthesis over the identified band")
    run.hinf_path = run.out / "controller_hinf.toml"
    r = run_tool(
        "retherm.synthesis.cli",
        ["--models", run.models, "--out", run.hinf_path, "--plots", run.out / "synthesis", "--quiet"],
        "synth.py",
    )
    print("\n".join(r.stdout.splitlines()[-40:]))
    chk = subprocess.run(
        [executable("retherm-engine"), "--config", run.hinf_path, "--check"], capture_output=True, text=True
    )
    print(f"retherm-engine --check {run.hinf_path.name}: {'valid' if chk.returncode == 0 else chk.stderr.strip()}")
    return chk.returncode == 0


def stage_designs(args, run: Run) -> None:
    stage(4, "the synthesised controllers over LCM, and the worst cases over the band")
    run.time_path = Path(args.time_config) if args.time_config else configs.config_path("controller_time.toml")
    run.mb_path = configs.config_path(configs.MODEL_BASED)
    for name, path, label, title in (
        (
            "H-inf",
            run.hinf_path,
            "hinf",
            f"H-infinity PID synthesised from the identified models ({run.hinf_path.name})",
        ),
        ("time design", run.time_path, "time", f"time-domain design, PID and prefilter ({run.time_path.name})"),
        (
            "model-based",
            run.mb_path,
            "model_based",
            f"model-based controller, the paper's PID as fallback ({run.mb_path.name})",
        ),
    ):
        run.rows[name], _ = shots_over_lcm(path, run.lcm_url, args.duration_ms, run.out, label, run.notes)
        print_shots(title, run.rows[name])
    designs = [
        ("paper PID", run.paper_cfg),
        ("H-inf (identified band)", retherm.LoadEngineConfigFile(str(run.hinf_path))),
        ("time design", retherm.LoadEngineConfigFile(str(run.time_path))),
        ("model-based", retherm.LoadEngineConfigFile(str(run.mb_path))),
    ]
    print(
        "\nworst cases over the paper's band (41 tau x 7 kappa x aims 30/40/50 degC, true temperature,"
        f" {args.duration_ms:.0f} ms shots, engine code in simulation):"
    )
    print(
        f"  {'design':<26} {'worst rise ms':>13} {'never reach':>11} {'worst M %':>9} {'T_ratio %':>15}"
        f" {'peak mW':>7} {'faults':>6} {'worst t99 ms':>12} {'peak over degC':>14}"
    )
    for name, cfg in designs:
        w = band_worst(cfg, duration_ms=args.duration_ms)
        run.worst.append((name, w))
        print(
            f"  {name:<26} {fmt(w.rise, 13)} {w.never:>6}/{w.shots:<4} {fmt(w.overshoot, 9)}"
            f" {w.ratio[0]:7.2f}-{w.ratio[1]:<7.2f} {w.peak_power:7.1f} {w.faults:>6}"
            f" {fmt(w.t99, 12, 1)} {fmt(w.over_c, 14)}"
        )
    print(
        "  (t99: when the true temperature covers 99 % of the rise, interpolated between the control instants;"
        " the band's own bound with 120 mW from loop start is at most 14 ms; noisy figures:"
        " benchmarks/bench_controllers.py)"
    )


def stage_campaign(args, run: Run) -> tuple[int, Path]:
    """The campaign over LCM with three of the designs, and its logs identified; its exit status and directory."""
    from datetime import datetime

    from retherm.campaign import cli as campaign

    stage(
        5,
        f"a treatment campaign over LCM: {args.campaign_sites} sites of the identified population x 5 aims,"
        " three controllers",
    )
    report_dir = (
        Path(args.report_dir)
        if args.report_dir
        else output_root() / "reports" / datetime.now().strftime("%Y%m%d-%H%M%S")
    )
    argv = ["--models", str(run.models), "--sites", str(args.campaign_sites), "--seed", str(args.seed)]
    argv += ["--lcm-url", run.lcm_url, "--out", str(report_dir)]
    for path in (run.paper_path, run.hinf_path, run.mb_path):
        argv += ["--config", str(path)]
    rc = campaign.main(argv)
    if (report_dir / "shots.csv").exists():
        from retherm.campaign.log_identification import format_summary, identify_campaign_logs

        print(
            "\nidentification from the campaign's own logs (lcm-logger -> every finished shot a data set,"
            " closed loop) against the sites it treated; |relative error| and median signed error:"
        )
        ident = identify_campaign_logs(report_dir, ("arx", "oe", "armax", "bj"))
        for label, text in ident.read_summary.items():
            print(f"  {label}: {text}")
        print("\n".join("  " + line for line in format_summary(ident).splitlines()))
    return rc, report_dir


def campaign_failures(report_dir: Path, run: Run) -> int:
    """1 when a campaign shot ended in a fault that host stalls do not cause, or
    commanded above its limit; 0 when every shot that did not end DONE faulted on
    a host stall in each of the campaign's attempts (each is added to the notes)."""
    from retherm.campaign.store import load_campaign

    camp = load_campaign(report_dir, traces=False)
    limits = {
        label: retherm.LoadEngineConfigFile(str(report_dir / "configs" / f"{label}.toml")).limits.power_max_mw
        for label in {s.config for s in camp.shots}
    }
    worse = 0
    for s in camp.shots:
        if s.figures.peak_power_mw > limits[s.config]:
            worse += 1
        elif s.outcome != "DONE":
            if is_host_stall_fault(s):
                run.notes.append(
                    f"campaign {s.config}, site {s.site.name} ({s.site.tau_ms:.2f} ms,"
                    f" {s.site.kappa_c_per_mw:.3f}, {s.aim_c:.0f} degC): every attempt faulted on a host stall"
                    f" ({s.fault})"
                )
            else:
                worse += 1
    return 1 if worse else 0


def usage_problem(args) -> str:
    """What is wrong with the command line ('' if nothing): URL, numbers, the time design's config."""
    try:
        check_lcm_url(args.lcm_url)
    except ValueError as e:
        return str(e)
    if not (math.isfinite(args.duration_ms) and args.duration_ms > 0):
        return f"--duration-ms {args.duration_ms}: must be a finite time > 0 ms"
    if args.sets < 4:
        return f"--sets {args.sets}: the correlation of the identified models needs at least 4 sets"
    if args.seed < 0 or args.campaign_sites < 0:
        return "--seed and --campaign-sites must be >= 0"
    if args.time_config is not None:
        try:
            retherm.LoadEngineConfigFile(str(args.time_config))
        except (ValueError, OSError) as e:
            return f"--time-config {args.time_config}: {e}"
    return ""


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.lcm_url is None:
        args.lcm_url = free_lcm_url("239.255.76.67")
    usage = usage_problem(args)
    if usage:  # before the first stage, not minutes into the run
        ap.error(usage)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        ap.error(f"--out {out}: cannot be created ({e})")
    try:
        paper_path = configs.config_path(configs.PAPER_PID)
        executable("retherm-engine")
        run = Run(out, args.lcm_url, paper_path, retherm.LoadEngineConfigFile(str(paper_path)))
        stage_paper(args, run)
        stage_identification(args, run)
        if not stage_synthesis(run):
            return 1
        stage_designs(args, run)
    except (TransportError, RuntimeError, FileNotFoundError, ValueError) as e:
        print(f"demo: {e}", file=sys.stderr)
        return 1
    campaign_rc, report_dir = stage_campaign(args, run) if args.campaign_sites > 0 else (0, None)
    if campaign_rc == 1:
        campaign_rc = campaign_failures(report_dir, run)
    for n in run.notes:
        print(f"note: {n}")
    if run.notes:
        print(
            f"note: {len(run.notes)} shot(s) were stopped by the engine on a host stall (probe silent > the OA"
            " timeout, or the loop late) and repeated; docs/engine.md has the figures of this VM"
        )
    plot(out, list(run.rows.items()), run.paper_cfg.limits.power_max_mw)
    plot_bound(out, run.worst)
    print(
        f"\nwrote {out}/fig8_paper_pid.png, {out}/sites_all_designs.png, {out}/t99_vs_bound.png, traces"
        f" shot_*.csv, models.json, controller_hinf.toml, sysid/ and synthesis/ figures"
    )
    if report_dir is not None:
        print(f"campaign report: {report_dir / 'report.md'}\n                 {report_dir / 'report.html'}")
    return 1 if campaign_rc else 0


def plot(out: Path, designs, power_max_mw: float) -> None:
    # Like the paper's Fig. 8: the paper's PID on its three sites.
    fig, (ax_t, ax_p) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    tc = ["tab:orange", "tab:red", "darkred"]
    pc = ["yellowgreen", "tab:green", "darkgreen"]
    for i, (res, _m) in enumerate(designs[0][1][:3]):
        tr, aim = res.trace, SITES[i][2]
        ax_t.plot(tr["t_ms"], tr["temperature_c"], color=tc[i], lw=1.6, label=f"T_aim {aim:.0f} degC")
        ax_t.axhline(aim, color=tc[i], ls=":", lw=0.8)
        ax_p.plot(tr["t_ms"], tr["power_mw"], color=pc[i], lw=1.6, label=f"P_L for {aim:.0f} degC")
    ax_p.axhline(power_max_mw, color="k", ls=":", lw=0.8, label="P_lim")
    ax_t.set_ylabel("T [degC]")
    ax_p.set_ylabel("P_L [mW]")
    ax_p.set_xlabel("t from loop start [ms]")
    ax_t.set_title("Paper's PID, engine and plant over LCM (cf. the paper's Fig. 8)")
    ax_t.legend(loc="lower right", fontsize=8)
    ax_p.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig8_paper_pid.png", dpi=100)
    plt.close(fig)

    # Every site, every design.
    fig, axes = plt.subplots(2, len(SITES), figsize=(3.2 * len(SITES), 6), sharex=True)
    colors = ["k", "tab:blue", "tab:red", "tab:green"]
    for j, (tau, kappa, aim) in enumerate(SITES):
        for (name, rows), c in zip(designs, colors):
            tr = rows[j][0].trace
            axes[0, j].plot(tr["t_ms"], tr["temperature_c"], color=c, lw=1.3, label=name)
            axes[1, j].plot(tr["t_ms"], tr["power_mw"], color=c, lw=1.3)
        axes[0, j].axhline(aim, color="gray", ls=":", lw=0.8)
        axes[1, j].axhline(power_max_mw, color="gray", ls=":", lw=0.8)
        axes[0, j].set_title(f"tau {tau:g} ms, kappa {kappa:g}", fontsize=9)
        axes[1, j].set_xlabel("t [ms]")
    axes[0, 0].set_ylabel("T [degC]")
    axes[1, 0].set_ylabel("P_L [mW]")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(
        "Shots over LCM: the paper's PID, the synthesised H-inf PID, the time-domain design and the"
        " model-based controller"
    )
    fig.tight_layout()
    fig.savefig(out / "sites_all_designs.png", dpi=90)
    plt.close(fig)


def plot_bound(out: Path, worst) -> None:
    """Time to 99 % of the rise against each site's 120 mW bound, every design (noise-free band grid)."""
    fig, axes = plt.subplots(1, len(worst), figsize=(3.6 * len(worst), 3.8), sharex=True, sharey=True)
    for ax, (name, w) in zip(axes, worst):
        t = np.where(np.isfinite(w.t99_all), w.t99_all, 200.0)
        ax.scatter(w.bound, t, s=5, alpha=0.5)
        xs = np.linspace(0, 15, 10)
        ax.plot(xs, xs, "k-", lw=0.8, label="bound")
        ax.plot(xs, 1.3 * xs + 2, "r--", lw=0.8, label="1.3 bound + 2 ms")
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("bound [ms]")
    axes[0].set_ylabel("time to 99 % [ms] (200 = never)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "t99_vs_bound.png", dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
