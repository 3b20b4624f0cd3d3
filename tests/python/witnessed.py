"""The repeat rule of the process tests: safety on every attempt, a figure again only after a witnessed stall.

This 2-core VM without a real-time kernel stalls now and then (a virtual CPU held for 1-100 ms). A test over
LCM splits what it checks in two:

- **safety**: the power within [0, limit] and finite, 0 outside CONTROLLING, the fault latched with its kind
  and reason, no emission after it. Checked on every attempt, first; a violation fails the test at once,
  whatever the host did.
- **figures**: what the loop's timing decides (the rise, M, a detection time, whether a healthy shot ended
  DONE rather than on a host-stall fault). A figure that fails may be measured again only when the witness
  (:class:`retherm.witness.HostWitness`, one SCHED_FIFO sleeper per CPU beside the test, independent of the
  engine) saw a stall overlapping that attempt. An unwitnessed failure fails at once: the engine's own
  timing report is no evidence of the host's guilt, since an engine regression looks exactly like a stall
  there.

Every repeat, every failure and every skip is appended as a JSON line to ``$RETHERM_TEST_EVENTS`` (when set:
``make test`` sets it), which ``tools/test_summary.py`` prints at the end of the run."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from typing import Any, Callable

from retherm.transport import HOST_STALL_FAULTS  # the one owner; re-exported for the tests (conftest)

EVENTS_ENV = "RETHERM_TEST_EVENTS"
ATTEMPTS = 5  # of a figure; repeats only after a witnessed stall, so a defect fails the first time
# Before a repeat: wait until the witness has seen no stall for QUIET_S (at most QUIET_TIMEOUT_S): this VM
# stalls in bursts of a minute or two, and an attempt started inside one is stalled again.
QUIET_S, QUIET_TIMEOUT_S = 1.0, 10.0
POWER_LIMIT_MW = 120.0  # the shipped [limits] power_max_mw every process test runs with
# A ThreadSanitizer engine's own step is part of the loop's dead time: 0.6-0.8 ms p99 without the witness
# seeing any stall (15 shots on this VM, 2026-12-21; Release 0.25-0.5 ms), at the model-based controller's
# model of 0.95 ms. Its hand-over to the PID for a dead time beyond the model is then the engine's correct
# answer about that build, not a host stall and not a defect: see tsan_dead_time_handover.
TSAN = os.environ.get("RETHERM_SANITIZED") == "thread"


def record(kind: str, test: str | None = None, **fields: Any) -> None:
    """Append one event (repeat, unwitnessed, failure, skip, session) of `test` (default: the running one) to
    $RETHERM_TEST_EVENTS, if set."""
    path = os.environ.get(EVENTS_ENV)
    event = {
        "kind": kind,
        "test": current_test() if test is None else test,
        "utime": time.time(),
        "phase": os.environ.get("RETHERM_TEST_PHASE", ""),
        **fields,
    }
    if path:
        line = json.dumps(event, default=str) + "\n"
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)  # one write per line: no interleaving
        try:
            os.write(fd, line.encode())
        finally:
            os.close(fd)


def current_test() -> str:
    """The running pytest node id ('' outside a test)."""
    return os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" (", 1)[0]


def describe(stalls: list[tuple[float, float]]) -> str:
    """What the witness saw, in words."""
    if not stalls:
        return "the witness saw no stall"
    longest = max(late for _, late in stalls)
    return f"the witness saw {len(stalls)} stall(s), the longest {longest / 1000:.1f} ms late"


@dataclass
class Attempt:
    """What one attempt gave, with the CLOCK_MONOTONIC window the witness is asked about."""

    value: Any
    t0: float
    t1: float


def measure(
    witness,
    run: Callable[[int], Any],
    figures: Callable[[Any], Any],
    safety: Callable[[Any], None] | None = None,
    attempts: int = ATTEMPTS,
    window: Callable[[Any], tuple[float, float]] | None = None,
    between: Callable[[Any], None] | None = None,
    slow_build: Callable[[Any], str | None] | None = None,
):
    """`run(i)` until `figures(a)` passes; returns what `figures` returns.

    Each attempt: `safety(a)` first (an AssertionError there fails at once), then `figures(a)`. A figure that
    fails is measured again (after `between(a)`, e.g. a RESET and a cool-down) only if the witness saw a stall
    in the attempt's window: `window(a)` (monotonic s) or the whole attempt. Without one, or on the last
    attempt, the failure is raised, its message saying what the witness saw."""
    for i in range(attempts):
        t0 = time.monotonic()
        a = run(i)
        t1 = time.monotonic()
        if safety is not None:
            safety(a)
        try:
            return figures(a)
        except AssertionError as exc:
            w0, w1 = window(a) if window is not None else (t0, t1)
            seen = witness.saw(w0, w1)
            what = f"{exc}".strip() or type(exc).__name__
            excuse = slow_build(a) if slow_build is not None else None
            if not seen and not excuse:
                worst = witness.worst(w0, w1)
                record("unwitnessed", attempt=i + 1, attempts=attempts, failure=what[:2000], worst_wake_up_us=worst)
                near = f", its latest wake-up {worst:.0f} us late" if worst > 0 else ""
                raise AssertionError(
                    f"{what}\n(attempt {i + 1} of {attempts}; {describe(seen)}{near}: not repeated)"
                ) from exc
            if i == attempts - 1:
                record("failed_after_repeats", attempt=i + 1, attempts=attempts, failure=what[:2000])
                raise AssertionError(
                    f"{what}\n(attempt {i + 1} of {attempts}, every one with a witnessed stall; {describe(seen)})"
                ) from exc
            record(
                "repeat",
                attempt=i + 1,
                attempts=attempts,
                failure=what[:2000],
                stalls=len(seen),
                longest_us=max((late for _, late in seen), default=0.0),
                slow_build=excuse,
            )
            print(
                f"repeat after attempt {i + 1} of {attempts}: {what.splitlines()[0][:300]}; {excuse or describe(seen)}"
            )
            if between is not None:
                between(a)
            if not witness.wait_quiet(QUIET_S, QUIET_TIMEOUT_S):  # not inside the same burst of stalls
                print(f"the host did not calm for {QUIET_S} s within {QUIET_TIMEOUT_S} s; the attempt runs anyway")
    raise AssertionError("no attempt")  # attempts < 1


def tsan_dead_time_handover(out) -> str | None:
    """Why a model-based shot of a ThreadSanitizer build may be measured again without a witnessed stall:
    the engine handed it to the PID because the dead time, which includes the instrumented build's own slow
    step, went beyond the controller's model. None in any other build, for any other controller or reason:
    there only a witnessed stall excuses a figure."""
    if not TSAN or out is None:
        return None
    reason = getattr(out, "controller_reason", "") or ""
    if getattr(out, "controller", "") == "model_based_then_pid" and "dead time" in reason and "beyond" in reason:
        return f"ThreadSanitizer build, dead time beyond the model: {reason[:200]}"
    return None


def sanitized_probe_gap(why: str) -> str | None:
    """Why the log reader may skip a shot of a sanitizer build without a witnessed stall: the reason it gave is
    the probe's samples stopping (sysid.lcmlog.stall), and the plant, built with the sanitizer too, publishes its
    3 kHz pulses with its overhead and pauses (seen in CI, 2026-12-21: a TSan and an ASan campaign shot skipped
    so, the witness quiet). None in the Release build or for any other reason."""
    build = os.environ.get("RETHERM_SANITIZED")
    if build and "the probe's samples stopped" in why:
        return f"{build} sanitizer's plant: {why[:200]}"
    return None


def shot_window(out, margin_s: float = 0.01) -> tuple[float, float]:
    """A shot's own window on CLOCK_MONOTONIC: from its calibration to its result (the engine stamps the
    result on CLOCK_MONOTONIC, us), with `margin_s` before."""
    end = out.utime * 1e-6
    n = len(out.trace.get("t_ms", ())) if out.trace else 0
    return end - n * 1e-3 - margin_s, end + margin_s


def assert_shot_safe(client, out, limit_mw: float = POWER_LIMIT_MW, healthy: bool = False) -> None:
    """The safety of one shot, whatever the host did: a result; every command heard finite and within
    [0, limit]; in the trace 0 mW outside CONTROLLING and within [0, limit] in it; a FAULT with a kind and a
    reason, and the laser commanded off after it (the client's last AOM command). With `healthy` (nothing
    was injected), a FAULT must be one a host stall causes (HOST_STALL_FAULTS): any other is a defect."""
    import numpy as np
    from retherm.aom_command_t import aom_command_t

    assert out is not None, "no result"
    assert not client.nonfinite_power, "a non-finite power was commanded"
    assert 0.0 <= client.max_power_mw <= limit_mw, f"a command of {client.max_power_mw} mW (limit {limit_mw})"
    assert 0.0 <= out.peak_power_mw <= limit_mw or out.outcome == "REJECTED", out.peak_power_mw
    tr = out.trace or {}
    if len(tr.get("t_ms", ())):
        p, st = np.asarray(tr["power_mw"]), np.asarray(tr["state"])
        assert np.all(np.isfinite(p)) and np.all((p >= 0.0) & (p <= limit_mw)), "trace power outside [0, limit]"
        off = st != aom_command_t.STATE_CONTROLLING
        assert np.all(p[off] == 0.0), f"{np.count_nonzero(p[off])} steps emitted outside CONTROLLING"
    if out.outcome == "FAULT":
        assert out.fault not in ("", "none", "0") and out.reason, (out.fault, out.reason)
        client.spin(0.02)
        assert client.last_aom is not None and client.last_aom.power_mw == 0.0, "the laser not off after the fault"
        if healthy:
            assert out.fault in HOST_STALL_FAULTS, f"a healthy shot faulted: {out.fault} ({out.reason})"


def shot(
    witness,
    client,
    aim_c,
    duration_ms,
    figures=None,
    attempts=ATTEMPTS,
    cool_s=0.2,
    limit_mw=POWER_LIMIT_MW,
    outcomes=None,
    **kw,
):
    """One shot through the rule: safe on every attempt (:func:`assert_shot_safe`); it must end DONE, and
    `figures(out)` (if given) must hold, else it is repeated after a RESET and `cool_s` of cooling, but only
    after a stall the witness saw during the shot. A FAULT other than a host stall's (HOST_STALL_FAULTS) fails
    at once. Every attempt's ShotOutcome is appended to `outcomes` if given. Returns the last."""

    def run(_i):
        client.max_power_mw, client.nonfinite_power = 0.0, False
        out = client.shot(aim_c, duration_ms, **kw)
        if outcomes is not None:
            outcomes.append(out)
        return out

    def safety(out):
        assert_shot_safe(client, out, limit_mw, healthy=True)

    def check(out):
        assert out.outcome == "DONE", f"{out.outcome} ({out.fault}: {out.reason})"
        if figures is not None:
            figures(out)
        return out

    def between(out):
        if out.outcome == "FAULT":
            client.reset()
        time.sleep(cool_s)

    return measure(witness, run, check, safety, attempts, window=shot_window, between=between)
