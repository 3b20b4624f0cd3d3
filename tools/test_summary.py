#!/usr/bin/env python3
"""The summary that ends `make test` (and `make stress`): what ran, what was repeated and why, what failed,
what was skipped.

Reads the JUnit files ctest wrote (--output-junit) and the events the test suites appended to
$RETHERM_TEST_EVENTS (tests/python/witnessed.py: every repeat with the witness's evidence, every failure, every
skip with its reason, every pytest session's counts), and the phase times tools/run_tests.sh recorded.

    python tools/test_summary.py --junit build/ctest-junit.xml --events build/test-events.jsonl
    python tools/test_summary.py --stress build/stress        # the table of make stress

Exit status: 0 when every test passed and none was skipped without leave, 1 otherwise, 2 on bad usage."""

from __future__ import annotations

import argparse
import json
import sys
import xml.etree.ElementTree as ET
from collections import Counter, defaultdict
from pathlib import Path


def read_events(path: Path) -> list[dict]:
    """The events of one run (an absent file: none). A line that is not JSON is reported, not fatal."""
    if not path.exists():
        return []
    events = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            events.append(json.loads(line))
        except ValueError:
            print(f"test_summary: {path}:{n}: not a JSON event: {line[:80]!r}", file=sys.stderr)
    return events


def read_junit(path: Path) -> list[dict]:
    """One dict per ctest test of a JUnit file: name, status (passed, failed, skipped), time_s."""
    root = ET.parse(path).getroot()
    suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
    cases = []
    for suite in suites:
        for case in suite.iter("testcase"):
            status = case.get("status") or "passed"
            if case.find("failure") is not None or case.find("error") is not None or status == "fail":
                status = "failed"
            elif case.find("skipped") is not None or status in ("notrun", "disabled"):
                status = "skipped"
            else:
                status = "passed"
            cases.append({"name": case.get("name", "?"), "status": status, "time_s": float(case.get("time", 0) or 0)})
    return cases


WALL = "wall-clock"  # the phases file's line for the whole run (tools/run_tests.sh), not a phase


def fmt_s(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m}m{s:02d}s" if m else f"{s}s"


def summarize(junits: list[tuple[str, Path]], events: list[dict], phases: list[tuple[str, int, float]]) -> int:
    """Print the summary; return the exit status."""
    bad = 0
    print("\n=== make test: summary ===")
    wall = [secs for name, _, secs in phases if name == WALL]
    phases = [p for p in phases if p[0] != WALL]
    if phases:
        print("phases (some run side by side):")
        for name, rc, secs in phases:
            print(f"  {name:<28} {'ok' if rc == 0 else f'FAILED (exit {rc})':<16} {fmt_s(secs):>8}")
            bad |= rc != 0
        if wall:
            print(f"  {'wall clock':<28} {'':<16} {fmt_s(wall[-1]):>8}")
    for label, path in junits:
        if not path.exists():
            print(f"{label}: no results ({path} missing: the phase did not run ctest)")
            continue
        cases = read_junit(path)
        count = Counter(c["status"] for c in cases)
        print(
            f"{label}: {len(cases)} ctest entries, {count['passed']} passed, {count['failed']} failed,"
            f" {count['skipped']} not run"
        )
        for c in cases:
            if c["status"] != "passed":
                print(f"    {c['status'].upper()}: {c['name']}")
        bad |= count["failed"] > 0 or count["skipped"] > 0
    sessions = [e for e in events if e["kind"] == "session"]
    if sessions:
        t = Counter()
        for e in sessions:
            t.update({k: e.get(k, 0) for k in ("passed", "failed", "skipped")})
        print(
            f"pytest: {len(sessions)} sessions, {t['passed']} tests passed, {t['failed']} failed,"
            f" {t['skipped']} skipped"
        )
    repeats = [e for e in events if e["kind"] == "repeat"]
    slow = sum(bool(e.get("slow_build")) for e in repeats)
    print(
        f"attempts repeated after a host stall the witness saw: {len(repeats) - slow}"
        f"{f', after a sanitizer build was too slow for the figure: {slow}' if slow else ''}"
    )
    for e in repeats:
        first = e.get("failure", "").splitlines()[0][:160] if e.get("failure") else ""
        why = (
            f"witness: {e.get('stalls')} stall(s), the longest {e.get('longest_us', 0) / 1000:.1f} ms late"
            if e.get("stalls")
            else f"no stall seen; {e.get('slow_build')}"
        )
        print(f"    {e['test']} attempt {e.get('attempt')} of {e.get('attempts')}: {first} [{why}]")
    unwitnessed = [e for e in events if e["kind"] in ("unwitnessed", "failed_after_repeats")]
    print(f"failures no witnessed stall explains: {sum(e['kind'] == 'unwitnessed' for e in unwitnessed)}")
    for e in unwitnessed:
        first = e.get("failure", "").splitlines()[0][:200] if e.get("failure") else ""
        why = "no stall seen" if e["kind"] == "unwitnessed" else "every attempt stalled"
        if e.get("worst_wake_up_us"):
            why += f"; the witness's latest wake-up {e['worst_wake_up_us']:.0f} us late"
        print(f"    {e['test']} attempt {e.get('attempt')} ({why}): {first}")
    not_compared = [e for e in events if e["kind"] == "not_compared"]
    if not_compared:
        print(f"shots left out of a comparison after a witnessed stall: {len(not_compared)}")
        for e in not_compared:
            print(f"    {e['test']}: {e.get('shot')} ({e.get('why')})")
    accepted = [e for e in events if e["kind"] == "accepted"]
    if accepted:
        print(f"outcomes accepted only because the witness saw the host stall: {len(accepted)}")
        for e in accepted:
            print(f"    {e['test']}: {e.get('failure')} ({e.get('why')})")
    skips = [e for e in events if e["kind"] == "skip"]
    print(f"skipped: {len(skips)}" + ("" if skips else " (none)"))
    for e in skips:
        print(f"    {e['test']}: {e.get('reason')}")
    print("result:", "FAILED" if bad else "passed")
    return 1 if bad else 0


def stress_table(root: Path) -> int:
    """The table of `make stress`: per test, in how many runs it failed and whether a witness explained each
    failure (run directories root/run-NN with ctest-junit.xml and events.jsonl)."""
    runs = sorted(p for p in root.glob("run-*") if p.is_dir())
    if not runs:
        print(f"test_summary: no runs in {root}", file=sys.stderr)
        return 2
    failed = defaultdict(list)  # ctest name -> runs it failed in
    repeats, unwitnessed, names = Counter(), Counter(), set()
    for k, run in enumerate(runs, 1):
        junit = run / "ctest-junit.xml"
        for c in read_junit(junit) if junit.exists() else []:
            names.add(c["name"])
            if c["status"] != "passed":
                failed[c["name"]].append(k)
        for e in read_events(run / "events.jsonl"):
            suite = "pytest." + Path(e["test"].split("::")[0]).stem if e.get("test") else ""
            if e["kind"] == "repeat":
                repeats[suite] += 1
            elif e["kind"] in ("unwitnessed", "failed_after_repeats"):
                unwitnessed[suite] += 1
    print(f"\n=== make stress: {len(runs)} runs of the LCM suites, no ctest re-run ===")
    print(f"{'suite':<42} {'failed runs':>11} {'unwitnessed':>11} {'repeats':>8}")
    for name in sorted(names):
        print(f"{name:<42} {len(failed[name]):>11} {unwitnessed[name]:>11} {repeats[name]:>8}")
        for k in failed[name]:
            print(f"    failed in run {k}")
    total_failed = sum(len(v) for v in failed.values())
    print(
        f"{'total':<42} {total_failed:>11} {sum(unwitnessed.values()):>11} {sum(repeats.values()):>8}"
        "   (unwitnessed: a failure no stall the witness saw explains)"
    )
    return 1 if total_failed else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--junit", action="append", default=[], metavar="LABEL=FILE", help="a ctest JUnit file")
    ap.add_argument("--events", type=Path, help="the events file ($RETHERM_TEST_EVENTS)")
    ap.add_argument("--phases", type=Path, help="phase times: lines 'name exit_status seconds'")
    ap.add_argument("--stress", type=Path, metavar="DIR", help="print the table of make stress instead")
    args = ap.parse_args(argv)
    if args.stress:
        return stress_table(args.stress)
    junits = []
    for spec in args.junit:
        label, sep, path = spec.partition("=")
        if not sep:
            ap.error(f"--junit {spec}: give LABEL=FILE")
        junits.append((label, Path(path)))
    phases = []
    if args.phases and args.phases.exists():
        for line in args.phases.read_text().splitlines():
            parts = line.rsplit(None, 2)
            if len(parts) == 3:
                phases.append((parts[0], int(parts[1]), float(parts[2])))
    events = read_events(args.events) if args.events else []
    return summarize(junits, events, phases)


if __name__ == "__main__":
    sys.exit(main())
