"""Treat many sites at every aim with one or more configs, over LCM or in simulation.

Every aim on every site through the real engine and plant processes over LCM
(udpm, ttl=0; the traffic recorded with lcm-logger), or with --sim the same
shots through the bindings (the engine's own code, simulated time, all
cores). Several configs are run side by side on the same sites and seeds.
Writes campaign.json, shots.csv and traces/ to --out, prints Table 2 beside
the paper's and the worst case over sites per config, and builds the report
(report.md and a self-contained report.html).

Exit status: 0 every shot ended DONE (shots a host stall stopped are repeated
and counted), 1 a shot ended in another fault or was rejected (the campaign
still completes and reports it), 2 bad usage or input, 3 the engine or a plant
failed, 130 interrupted (3 and 130: every shot treated before is written, and
campaign.json's "status" says how the campaign ended).

Examples
--------
    python tools/campaign.py --sim --sites 2000                  # 10,000 shots, paper PID and model-based
    python tools/campaign.py --sites 20 --aims 30,40,50          # over LCM
    python tools/campaign.py --models out/demo/models.json --config config/controller.toml
    retherm-campaign --sim --sites 20 --out campaign1        # installed: the shipped configs, anywhere
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

from retherm import _core, configs
from retherm.campaign import lcm_runner, provenance, sim_runner, sites, stats
from retherm.campaign.progress import ProgressPublisher
from retherm.campaign.store import Campaign, write_campaign
from retherm.locations import checkout, output_root
from retherm.transport import DEFAULT_LCM_URL, check_lcm_url, free_lcm_url

#: the configs run by default (shipped with retherm, see retherm.configs)
DEFAULT_CONFIG_NAMES = (configs.PAPER_PID, configs.MODEL_BASED)
DEFAULT_AIMS = (30.0, 35.0, 40.0, 45.0, 50.0)


@dataclass
class ConfigRun:
    """One config of the campaign: its label, file, text as read and the engine's parse of it."""

    label: str
    path: Path
    text: str
    cfg: _core.EngineConfig


@dataclass
class Plan:
    """A checked campaign: what runs where, before anything runs."""

    configs: list[ConfigRun]
    aims: list[float]
    sites: list[sites.Site]
    url: str
    out: Path

    @property
    def n_shots(self) -> int:
        return len(self.sites) * len(self.aims) * len(self.configs)


def default_configs() -> list[Path]:
    """The configs a campaign runs without --config."""
    return [configs.config_path(name) for name in DEFAULT_CONFIG_NAMES]


def parser() -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n")
    ap = argparse.ArgumentParser(
        prog="campaign",
        description="\n\n".join(doc[:3]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n\n".join(doc[3:]),
    )
    ap.add_argument(
        "--config",
        action="append",
        type=Path,
        metavar="FILE",
        help="engine config (repeat for several side by side; default the shipped paper_pid.toml and"
        " model_based.toml, see retherm.configs)",
    )
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--truth", type=Path, metavar="FILE", help="sites of a truth file (tools/gen_data.py truth.csv)")
    src.add_argument(
        "--models",
        type=Path,
        metavar="FILE",
        help="sites of the identified population (the BJ models of tools/identify.py's models.json)",
    )
    ap.add_argument(
        "--sites",
        type=int,
        default=None,
        help="number of sites (default 20 from the paper's band; with --truth/--models: all of them)",
    )
    ap.add_argument(
        "--aims",
        default=",".join(f"{a:g}" for a in DEFAULT_AIMS),
        help="aim temperatures, degC (default 30,35,40,45,50)",
    )
    ap.add_argument("--noise-c", type=float, default=0.5, help="OA probe noise per sample, degC (default 0.5)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the sites and the probe noise (default 1)")
    ap.add_argument("--duration-ms", type=float, default=200.0, help="closed-loop time per shot (default 200)")
    ap.add_argument("--start-c", type=float, default=20.0, help="site temperature before each shot (default 20)")
    ap.add_argument(
        "--dose",
        type=float,
        default=0.0,
        metavar="OMEGA",
        help="dose-guided shots: end each at this thermal dose (docs/dose.md) or at the config's irradiation cap;"
        " --duration-ms is then not used (default 0: fixed-time shots)",
    )
    ap.add_argument(
        "--actuation-delay-us",
        type=float,
        default=0.0,
        help="the laser bridge applies each command this long after the step, us: over LCM the plant's"
        " --actuation-delay-us (on top of the transport), in --sim the simulation's (default 0)",
    )
    ap.add_argument(
        "--actuation-jitter-us",
        type=float,
        default=0.0,
        help="plus a delay uniform on [0, this] per command, us (default 0)",
    )
    ap.add_argument("--sim", action="store_true", help="simulate through the bindings instead of over LCM")
    ap.add_argument("--workers", type=int, default=None, help="--sim: worker processes (default: every CPU)")
    ap.add_argument(
        "--attempts", type=int, default=6, help="tries of a shot that host stalls stop (default 6; over LCM only)"
    )
    ap.add_argument(
        "--lcm-url",
        default=None,
        help="LCM URL (default: a random port on 239.255.76.69 with ttl=0, never an engine a user runs"
        f" on {DEFAULT_LCM_URL})",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory, new or empty (default reports/<date-time>: the checkout's, else under the current"
        " directory)",
    )
    ap.add_argument("--no-report", action="store_true", help="do not build report.md / report.html")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def _aims(text: str) -> list[float]:
    try:
        aims = [float(a) for a in text.split(",") if a.strip()]
    except ValueError:
        raise ValueError(f"--aims must be comma-separated numbers in degC, got {text!r}") from None
    if not aims:
        raise ValueError("--aims is empty")
    return aims


def _labels(paths: list[Path]) -> list[str]:
    labels, seen = [], {}
    for p in paths:
        base = p.stem
        seen[base] = seen.get(base, 0) + 1
        labels.append(base if seen[base] == 1 else f"{base}_{seen[base]}")
    return labels


def _draw_sites(args) -> list[sites.Site]:
    if args.truth:
        return sites.truth_sites(args.truth, args.sites, args.seed)
    if args.models:
        return sites.model_sites(args.models, args.sites, args.seed)
    return sites.paper_band_sites(args.sites or 20, args.seed)


def _command(argv: list[str] | None) -> str:
    """How this campaign is rerun (campaign.json's "command")."""
    script = Path(sys.argv[0]).name == "retherm-campaign" or checkout() is None
    words = ["retherm-campaign"] if script else ["python", "tools/campaign.py"]
    return " ".join([*words, *(argv if argv is not None else sys.argv[1:])])


def _load_configs(paths: list[Path]) -> list[ConfigRun]:
    runs = []
    for label, p in zip(_labels(paths), paths):
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{p}: not UTF-8 text ({exc})") from None
        runs.append(ConfigRun(label, p, text, _core.ParseEngineConfig(text, str(p))))
    return runs


#: --seed's range: the probe seeds derived from it (seed x 1000003 + ...) stay within the plant's uint64
SEED_MAX = 2**32 - 1


def _check_options(args: argparse.Namespace) -> None:
    """The numeric options, each named when wrong; the probe's and the site's with the plant's own C++ ranges."""
    if args.sites is not None and args.sites < 1:
        raise ValueError(f"--sites must be >= 1, got {args.sites}")
    if not 0 <= args.seed <= SEED_MAX:
        raise ValueError(f"--seed must be in [0, {SEED_MAX}], got {args.seed}")
    if not (math.isfinite(args.duration_ms) and args.duration_ms > 0):
        raise ValueError(f"--duration-ms must be a finite number > 0, got {args.duration_ms}")
    if args.attempts < 1:
        raise ValueError(f"--attempts must be >= 1, got {args.attempts}")
    if not (math.isfinite(args.dose) and args.dose >= 0):
        raise ValueError(f"--dose must be a finite thermal dose >= 0 (0: none), got {args.dose}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    for option in ("--actuation-delay-us", "--actuation-jitter-us"):  # the plant's and the simulation's range
        v = getattr(args, option[2:].replace("-", "_"))
        if not (math.isfinite(v) and 0.0 <= v <= 1e5):
            raise ValueError(f"{option} must be a finite number in [0, 100000] us, got {v}")
    probe = _core.OaProbeParams()
    probe.noise_c = args.noise_c
    site = _core.ThermalSiteParams()
    site.start_temperature_c = args.start_c
    for option, params in (("--noise-c", probe), ("--start-c", site)):
        try:
            params.Validate()
        except ValueError as exc:
            raise ValueError(f"{option} {getattr(args, option[2:].replace('-', '_'))}: {exc}") from None


def _check_out(out: Path) -> None:
    """--out is new, or an empty directory: never a file, nor a directory of other files to overwrite."""
    if not out.exists():
        return
    if not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory; choose another --out")
    if (out / "campaign.json").exists():
        raise ValueError(f"{out} already holds a campaign; choose another --out")
    if any(out.iterdir()):
        raise ValueError(
            f"--out {out} holds other files and no campaign.json: not writing into it; choose another --out"
        )


def _plan(args: argparse.Namespace) -> Plan:
    """Check the command line against the engine's and the plant's own rules.

    Raises
    ------
    OSError, ValueError, RuntimeError
        With the message to print (exit status 2).
    """
    aims = _aims(args.aims)
    _check_options(args)
    if any(a <= args.start_c for a in aims):
        raise ValueError(f"every aim must be above the start temperature {args.start_c} degC: {aims}")
    runs = _load_configs(args.config or default_configs())
    for a in aims:  # the engine's own validation of a shot request, before anything runs
        for run in runs:
            request = _core.ShotRequest(1, a, args.duration_ms, 0.0, args.start_c, args.dose)
            why = _core.ValidateShotRequest(request, run.cfg)
            if why:
                raise ValueError(f"{run.label}: the engine would reject the shot at {a:g} degC: {why}")
    chosen = _draw_sites(args)  # every site checked against the plant's ranges as it is read
    url = args.lcm_url or free_lcm_url("239.255.76.69")
    if not args.sim:
        check_lcm_url(url)
    out = args.out or output_root() / "reports" / datetime.now().strftime("%Y%m%d-%H%M%S")
    _check_out(out)
    return Plan(runs, aims, chosen, url, out)


def _site_source(args: argparse.Namespace) -> str:
    if args.truth:
        return "truth " + str(args.truth)
    return "models " + str(args.models) if args.models else "paper band"


def _metadata(args: argparse.Namespace, plan: Plan, argv: list[str] | None) -> dict:
    """campaign.json's record of the campaign (what ran, with what, where)."""
    root = checkout()
    return {
        "command": _command(argv),
        "date": provenance.now_utc(),
        "mode": "sim" if args.sim else "lcm",
        "lcm_url": None if args.sim else plan.url,
        "seed": args.seed,
        "aims_c": plan.aims,
        "noise_c": args.noise_c,
        "actuation_delay_us": args.actuation_delay_us,
        "actuation_jitter_us": args.actuation_jitter_us,
        "duration_ms": args.duration_ms,
        "dose_target": args.dose,
        "start_c": args.start_c,
        "site_source": _site_source(args),
        "models": str(args.models.resolve()) if args.models else None,
        "models_sha256": provenance.sha256_file(args.models) if args.models else None,
        "sites": [s.__dict__ for s in plan.sites],
        "configs": [
            {
                "label": run.label,
                "path": str(run.path.resolve()),
                "copy": f"configs/{run.label}.toml",
                "sha256": provenance.sha256_file(run.path),
                "controller": str(run.cfg.controller_type).split(".")[-1].removeprefix("k"),
                "power_max_mw": run.cfg.limits.power_max_mw,
            }
            for run in plan.configs
        ],
        "versions": provenance.versions(),
        "git": provenance.git_revision(root) if root is not None else "",
        "machine": provenance.machine(),
    }


def _run_sim(args: argparse.Namespace, plan: Plan, camp: Campaign, bar) -> None:
    jobs = [
        (i, s, a, args.seed * 1_000_003 + 1000 * i + j + 1)
        for i, s in enumerate(plan.sites)
        for j, a in enumerate(plan.aims)
    ]
    for run in plan.configs:
        if bar:
            bar.set_description(run.label)
        sim_runner.run_sim(
            run.text,
            run.label,
            jobs,
            args.noise_c,
            args.duration_ms,
            args.start_c,
            args.workers,
            bar.update if bar else None,
            into=camp.shots,
            actuation_delay_us=args.actuation_delay_us,
            actuation_jitter_us=args.actuation_jitter_us,
            dose_target=args.dose,
        )


def _run_lcm(args: argparse.Namespace, plan: Plan, camp: Campaign, bar) -> None:
    from retherm.transport import EngineClient

    with EngineClient(plan.url) as client:
        announce = ProgressPublisher(client.lc, plan.out.name, plan.n_shots)  # for a console on the same URL
        jobs = [(i, s, plan.aims, args.seed * 1000 + i + 1) for i, s in enumerate(plan.sites)]
        configs = [lcm_runner.LcmConfig(run.path, run.label, run.cfg.limits.power_max_mw) for run in plan.configs]
        camp.meta["engine"] = {}
        camp.meta["order"] = "interleaved: every site with each config in turn, the order rotating from site to site"
        try:
            _, summary = lcm_runner.run_lcm(
                configs,
                jobs,
                args.noise_c,
                args.duration_ms,
                args.start_c,
                plan.url,
                plan.out,
                client,
                args.attempts,
                bar.update if bar else None,
                announce,
                into=camp.shots,
                on_config=bar.set_description if bar else None,
                dose_target=args.dose,
                plant_extra=[
                    "--actuation-delay-us",
                    args.actuation_delay_us,
                    "--actuation-jitter-us",
                    args.actuation_jitter_us,
                ],
            )
            camp.meta["engine"] = summary
        finally:
            announce.finish()


def _run(args: argparse.Namespace, plan: Plan, camp: Campaign) -> int:
    """Treat every shot into camp.shots; 0, or 3 (the engine or a plant failed) or 130 (interrupted).

    However the campaign stops, camp.shots holds every shot treated so far and
    campaign.json's "status" (complete, failed, interrupted) and "error" say how.
    """
    bar = None
    if not args.no_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=plan.n_shots, unit="shot", desc="campaign", file=sys.stderr)
    rc = 0
    try:
        (_run_sim if args.sim else _run_lcm)(args, plan, camp, bar)
        camp.meta.update(status="complete", error=None)
    except lcm_runner.CampaignError as exc:
        camp.meta.update(status="failed", error=str(exc))
        rc = 3
    except KeyboardInterrupt:
        camp.meta.update(status="interrupted", error="interrupted (SIGINT)")
        rc = 130
    finally:
        if bar:
            bar.close()
    if rc:
        print(f"campaign: {camp.meta['error']}; writing the {len(camp.shots)} shots treated so far", file=sys.stderr)
    return rc


def _print_results(args: argparse.Namespace, plan: Plan, camp: Campaign, summary: list[stats.ConfigStats]) -> None:
    meta = camp.meta
    print(
        f"\n{meta['shots']} shots ({len(plan.sites)} sites x {len(plan.aims)} aims x {len(plan.configs)} configs,"
        f" {'simulated' if args.sim else 'over LCM'}) in {meta['wall_s']:.1f} s\n"
    )
    print("Table 2 (measured temperature, shots that ended DONE, mean +- std):")
    print(stats.format_table2(summary))
    print("\nWorst case over sites and aims (t99/bnd: time to 99 % of the rise over the 120 mW bound):")
    print(stats.format_worst(summary))
    print(
        "\nThermal dose Omega at laser-off (docs/dose.md; true: the site's true temperature's, simulated or the"
        " plant's):"
    )
    print(stats.format_dose(camp.shots))
    if meta["status"] != "complete":
        print(
            f"campaign stopped ({meta['status']}) after {meta['shots']} of {meta['shots_planned']} shots:"
            f" {meta['error']}"
        )
    if not args.no_report:
        from retherm.campaign import report

        md, html = report.write_report(plan.out)
        print(f"\nreport: {md}\n        {html}")
    print(f"campaign data: {plan.out}/shots.csv, {plan.out}/campaign.json, {plan.out}/traces/")


def _write(plan: Plan, camp: Campaign, wall_s: float) -> list[stats.ConfigStats]:
    """campaign.json, shots.csv and traces/ of the shots treated (all, or so far); the statistics per config."""
    camp.meta["wall_s"] = round(wall_s, 2)
    camp.meta["shots"] = len(camp.shots)
    summary = [
        stats.config_stats(camp.of(run.label), run.cfg.limits.power_max_mw)
        for run in plan.configs
        if camp.of(run.label)
    ]
    camp.meta["stats"] = [asdict(st) for st in summary]
    write_campaign(plan.out, camp)
    return summary


def main(argv: list[str] | None = None) -> int:
    """Run a campaign; returns the exit status (see the module doc)."""
    args = parser().parse_args(argv)
    try:
        plan = _plan(args)
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    return run_plan(args, plan, argv)


def run_plan(args: argparse.Namespace, plan: Plan, argv: list[str] | None = None) -> int:
    """Treat the shots of a checked plan, write every shot treated (whatever stops the campaign) and report."""
    try:
        plan.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"campaign: cannot create --out {plan.out}: {exc}", file=sys.stderr)
        return 2
    camp = Campaign(_metadata(args, plan, argv))
    (plan.out / "configs").mkdir(exist_ok=True)
    for run in plan.configs:  # the configs as run, beside the results (their sha256 is in campaign.json)
        (plan.out / "configs" / f"{run.label}.toml").write_text(run.text)
    # until _run says otherwise: an error it does not expect (its traceback follows) still leaves the shots written
    camp.meta.update(status="failed", error="an unexpected error (see its traceback)", shots_planned=plan.n_shots)
    t0 = time.monotonic()
    try:
        rc = _run(args, plan, camp)
    finally:
        summary = _write(plan, camp, time.monotonic() - t0)
    _print_results(args, plan, camp, summary)
    if rc:
        return rc
    bad = [st for st in summary if st.done < st.shots or st.above_limit]
    for st in bad:
        print(
            f"campaign: {st.config}: {st.shots - st.done} of {st.shots} shots did not end DONE {st.faults};"
            f" {st.above_limit} above the power limit",
            file=sys.stderr,
        )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
