"""Identification from a campaign's own logs, judged against the sites it treated.

Every finished shot in a campaign's lcm-logger files becomes a data set
(``retherm.sysid.lcmlog``: the commanded power and the measured rise from
loop start); each is fitted with the structures asked for, and matched by its
shot id to the site the campaign treated, whose true tau and kappa are known.
These are closed-loop data: docs/sysid.md says what that does to each
structure and what a shot's excitation allows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import retherm.sysid as sid
from retherm.campaign.lcm_runner import log_files
from retherm.campaign.store import load_campaign
from retherm.sysid.lcmlog import read_logs


@dataclass(frozen=True)
class LogFit:
    config: str
    shot_id: int
    site: str
    aim_c: float
    structure: str
    true_tau_ms: float
    true_kappa: float
    tau_ms: float
    kappa: float
    flagged: bool

    @property
    def tau_rel_err(self) -> float:
        return (self.tau_ms - self.true_tau_ms) / self.true_tau_ms

    @property
    def kappa_rel_err(self) -> float:
        return (self.kappa - self.true_kappa) / self.true_kappa


@dataclass
class LogIdentification:
    fits: list[LogFit]
    read_summary: dict[str, str]  # config -> what the log reader made of its log
    failed: int  # data sets a structure could not fit
    skipped: dict[str, dict[str, int]] = field(default_factory=dict)  # config -> shots left out, by reason
    datasets: dict[str, list] = field(default_factory=dict)  # config -> its data sets (with keep > 0)
    examples: list[tuple] = field(default_factory=list)  # (config, Dataset, model) of the first `keep` per config

    def summary(self) -> list[dict]:
        """Per config and structure: shots, median / p90 of |relative error| and median signed error, %."""
        rows = []
        for key in sorted({(f.config, f.structure) for f in self.fits}):
            fs = [f for f in self.fits if (f.config, f.structure) == key and not f.flagged]
            if not fs:
                continue
            row = {
                "config": key[0],
                "structure": key[1],
                "shots": len(fs),
                "flagged": sum(1 for f in self.fits if (f.config, f.structure) == key and f.flagged),
            }
            for name in ("tau", "kappa"):
                e = np.array([getattr(f, f"{name}_rel_err") for f in fs]) * 100
                row[f"{name}_median_abs_pct"] = float(np.median(np.abs(e)))
                row[f"{name}_p90_abs_pct"] = float(np.percentile(np.abs(e), 90))
                row[f"{name}_bias_pct"] = float(np.median(e))
            rows.append(row)
        return rows


def identify_campaign_logs(
    campaign_dir: Path | str, structures=("bj",), configs=None, keep: int = 0
) -> LogIdentification:
    """Fit every finished shot of the campaign's logs (``lcm/<config>/<site>.lcmlog``) and match it to its site.

    keep: also return each config's data sets and its first `keep` (data set, model) pairs, for figures.
    """
    campaign_dir = Path(campaign_dir)
    camp = load_campaign(campaign_dir, traces=False)
    out = LogIdentification([], {}, 0)
    for label in configs or camp.configs():
        logs = log_files(campaign_dir, label)
        if not logs:
            raise FileNotFoundError(
                f"{campaign_dir / 'lcm' / label}: no log of config {label} (was the campaign run with --sim?)"
            )
        by_id = {s.shot_id: s for s in camp.of(label) if s.shot_id}
        res = read_logs(logs)
        out.read_summary[label] = res.summary()
        out.skipped[label] = dict(res.skipped)
        if keep:
            out.datasets[label] = list(res.datasets)
        kept = 0
        for ds in res.datasets:
            shot = by_id.get(int(ds.metadata.get("shot_id", 0)))
            if shot is None:  # an attempt the campaign repeated (a host stall), or not of this campaign
                continue
            for st in structures:
                try:
                    m = sid.fit(ds.delta_t_c, ds.power_mw, st, ts=ds.ts_s, name=ds.name)
                except (sid.IdentificationError, ValueError, np.linalg.LinAlgError):
                    out.failed += 1
                    continue
                if kept < keep:
                    out.examples.append((label, ds, m))
                    kept += 1
                out.fits.append(
                    LogFit(
                        label,
                        shot.shot_id,
                        shot.site.name,
                        shot.aim_c,
                        st,
                        shot.site.tau_ms,
                        shot.site.kappa_c_per_mw,
                        float(m.tau_ms),
                        float(m.kappa),
                        bool(m.flags) or not math.isfinite(m.tau_ms),
                    )
                )
    return out


def format_summary(ident: LogIdentification) -> str:
    head = (
        f"{'config':<18} {'structure':<9} {'shots':>5} {'flagged':>7} | {'tau |err| median':>16} {'p90':>6}"
        f" {'bias':>6} | {'kappa |err| median':>18} {'p90':>6} {'bias':>6}   (%)"
    )
    lines = [head]
    for r in ident.summary():
        lines.append(
            f"{r['config']:<18} {r['structure']:<9} {r['shots']:>5} {r['flagged']:>7} |"
            f" {r['tau_median_abs_pct']:>16.2f} {r['tau_p90_abs_pct']:>6.2f} {r['tau_bias_pct']:>+6.2f} |"
            f" {r['kappa_median_abs_pct']:>18.2f} {r['kappa_p90_abs_pct']:>6.2f}"
            f" {r['kappa_bias_pct']:>+6.2f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m retherm.campaign.log_identification DIR``: exit 0 done, 2 bad input."""
    import argparse
    import json
    import sys

    from retherm.campaign.store import CampaignFormatError

    ap = argparse.ArgumentParser(
        prog="python -m retherm.campaign.log_identification",
        description="Identify the sites of a campaign over LCM from its own lcm-logger"
        " logs and compare with the sites it treated.",
    )
    ap.add_argument("campaign", type=Path, help="campaign directory (tools/campaign.py --out, not --sim)")
    ap.add_argument("--structures", default="arx,oe,armax,bj", help="comma-separated (default arx,oe,armax,bj)")
    ap.add_argument("--json", type=Path, default=None, help="write every fit and the summary here")
    args = ap.parse_args(argv)
    structures = [s.strip() for s in args.structures.split(",") if s.strip()]
    bad = [s for s in structures if s not in sid.STRUCTURES]
    if bad or not structures:
        ap.error(f"unknown structure(s) {bad}; choose from {sorted(sid.STRUCTURES)}")
    try:
        ident = identify_campaign_logs(args.campaign, structures)
    except (FileNotFoundError, CampaignFormatError, OSError) as exc:
        print(f"log_identification: {exc}", file=sys.stderr)
        return 2
    for label, text in ident.read_summary.items():
        print(f"{label}: {text}")
    print(format_summary(ident))
    if args.json:
        from dataclasses import asdict

        args.json.write_text(
            json.dumps(
                {"summary": ident.summary(), "fits": [asdict(f) for f in ident.fits], "failed": ident.failed}, indent=1
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
