"""Send one shot to a running retherm engine, wait for its result, print the
metrics, and optionally write the 1 kHz trace to CSV.

Exit status: 0 shot DONE (with --dose: the dose reached), 1 shot ended in FAULT,
STOPPED (an interlock) or was REJECTED, or a --dose shot reached its cap first (or the engine
is in a latched FAULT and --reset was not given), 2 bad usage (checked before
the shot is requested: an --out that exists, is a directory or cannot be
created is refused then, not after the laser has fired), 3 no answer from the
engine (is it running?), 4 the trace could not be written.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from retherm.aom_command_t import aom_command_t
from retherm.metrics import fit_overshoot_pct
from retherm.outputs import file_problem
from retherm.trace_io import write_trace_csv
from retherm.transport import DEFAULT_LCM_URL, FAULT_NAMES, EngineClient, TransportError, check_lcm_url


def _f(v: float, unit: str) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.2f} {unit}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--aim-c", type=float, required=True, help="aim temperature, degC (absolute)")
    ap.add_argument("--duration-ms", type=float, default=100.0, help="closed-loop time after calibration (default 100)")
    ap.add_argument("--max-irradiation-ms", type=float, default=0.0, help="cap on irradiation (default: the config's)")
    ap.add_argument("--start-c", type=float, default=0.0, help="known site temperature (default: the config's)")
    ap.add_argument(
        "--dose",
        type=float,
        default=0.0,
        metavar="OMEGA",
        help="end the irradiation at this thermal dose (the Arrhenius integral of the config's [dose], e.g. 1.0)"
        " or at --max-irradiation-ms; --duration-ms is then not used (default 0: a fixed-time shot)",
    )
    ap.add_argument("--shot-id", type=int, default=None, help="shot id (default: from the clock)")
    ap.add_argument(
        "--out", metavar="CSV", help="write the trace here (t_ms,temperature_c,power_mw,state,reference_c,dose)"
    )
    ap.add_argument("--overwrite", action="store_true", help="replace an existing --out file (default: refuse it)")
    ap.add_argument("--reset", action="store_true", help="send RESET first (clears a latched fault)")
    ap.add_argument("--timeout-s", type=float, default=5.0, help="how long to wait for the result")
    ap.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help=f"LCM URL (default {DEFAULT_LCM_URL})")
    args = ap.parse_args(argv)
    try:
        check_lcm_url(args.lcm_url)
    except ValueError as e:
        ap.error(str(e))
    if not (math.isfinite(args.dose) and args.dose >= 0.0):
        ap.error(f"--dose {args.dose}: must be a finite thermal dose >= 0 (0: none)")
    if not (math.isfinite(args.timeout_s) and args.timeout_s > 0.0):
        ap.error(f"--timeout-s {args.timeout_s}: must be a finite number of seconds > 0")
    if args.shot_id is not None and not -(1 << 63) <= args.shot_id < (1 << 63):
        ap.error(f"--shot-id {args.shot_id}: does not fit the message's int64 (the engine takes ids >= 1)")
    if args.out is not None:
        problem = _out_problem(args.out, args.overwrite)
        if problem:
            ap.error(problem)

    client = EngineClient(args.lcm_url)
    try:
        status = client.wait_for_status(args.timeout_s)
        if status.state == aom_command_t.STATE_FAULT and not args.reset:  # a latched fault is cleared only when asked
            print(
                f"shot: the engine is in FAULT ({FAULT_NAMES.get(status.fault, status.fault)}:"
                f" {status.fault_reason}); clear it with --reset once the cause is understood",
                file=sys.stderr,
            )
            return 1
        if args.reset or status.state == aom_command_t.STATE_DONE:  # a finished shot is cleared without asking
            client.reset()
            client.spin(0.01)
        out = client.shot(
            args.aim_c,
            args.duration_ms,
            args.max_irradiation_ms,
            args.start_c,
            args.shot_id,
            args.timeout_s,
            dose_target=args.dose,
        )
    except TransportError as e:
        print(f"shot: {e}", file=sys.stderr)
        return 3
    written = None
    if args.out and out.outcome != "REJECTED":  # the trace first: a closed stdout must not lose it
        try:
            written = write_trace_csv(args.out, out.trace)
        except OSError as e:
            print(f"shot: cannot write the trace to {args.out}: {e}", file=sys.stderr)
            return 4
    try:
        _print_outcome(out, written)
    except BrokenPipeError:  # stdout closed (e.g. | head): the figures are in the trace and the engine's log
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0 if out.outcome == "DONE" and (out.dose_target <= 0 or out.dose_reached) else 1


def _out_problem(out: str, overwrite: bool) -> str:
    """Why the trace could not be written to `out` ('' if it can): checked before the shot."""
    if out and Path(out).is_file() and Path(out).stat().st_size > 0 and not overwrite:  # an empty file: nothing lost
        return f"--out {out}: exists (give --overwrite to replace it)"
    return file_problem(out, "--out")


def _print_outcome(out, written) -> None:
    print(f"shot {out.shot_id}: {out.outcome}" + (f" ({out.fault}: {out.reason})" if out.reason else ""))
    if out.outcome == "REJECTED":
        return
    print(f"  aim          {out.aim_c:.2f} degC")
    print(f"  t_rise       {_f(out.t_rise_ms, 'ms')}")
    print(f"  M            {_f(out.overshoot_pct, '%')}")
    if out.trace["t_ms"].size and out.aim_c > 0:
        m_fit = fit_overshoot_pct(out.trace["t_ms"], out.trace["temperature_c"], out.aim_c)
        print(f"  M_fit        {_f(m_fit, '%')}  (7th-order polynomial fit, as the paper)")
    print(f"  T_ratio      {_f(out.t_ratio_pct, '%')}")
    print(f"  peak T       {_f(out.peak_temperature_c, 'degC')}")
    print(f"  peak power   {_f(out.peak_power_mw, 'mW')}")
    print(f"  energy       {_f(out.energy_mj, 'mJ')}")
    dose = f"  dose         Omega {out.dose:.4g}"
    if math.isfinite(out.dose_rel_sd):
        dose += f" +- {out.dose_rel_sd * 100:.1f} % (1 sd, from the calibration)"
    if out.dose_target > 0:
        dose += f" (target {out.dose_target:.4g}: " + (
            f"reached at {out.t_dose_ms:.1f} ms, laser off)" if out.dose_reached else "not reached)"
        )
    print(dose)
    print(f"  controller   {out.controller}" + (f" ({out.controller_reason})" if out.controller_reason else ""))
    if out.controller != "pid":
        print(
            f"  site est.    tau {_f(out.estimated_tau_ms, 'ms')}, kappa {_f(out.estimated_kappa_c_per_mw, 'degC/mW')}"
        )
    t = out.timing
    if t:
        print(
            f"  loop         {t['steps_on_sample']} steps on the probe's pulse,"
            f" {t['steps_on_lost_pulse']} on a lost pulse, {t['steps_on_clock']} on the backstop;"
            f" sample age {t['sample_age_mean_us']:.0f} us mean;"
            f" pulse -> command p99 {t['sample_to_command_p99_us']:.0f} us"
        )
    d = out.dead_time
    if d and d.get("observations", 0) > 0:
        planned = (
            f"; planned with {d['planned_us']:.0f} us in [{d['planned_lo_us']:.0f}, {d['planned_hi_us']:.0f}]"
            if d["planned_us"] == d["planned_us"]  # not NaN: the model-based controller planned with it
            else ""
        )
        print(
            f"  dead time    {d['mean_us']:.0f} us mean, p99 {d['p99_us']:.0f} us, max {d['max_us']:.0f} us"
            f" (sample -> laser, the last {d['observations']} commands, {d['late']} late){planned}"
        )
    if written is not None:
        print(f"  trace        {written} ({len(out.trace['t_ms'])} rows)")


if __name__ == "__main__":
    sys.exit(main())
