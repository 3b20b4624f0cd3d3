"""The engine's OA sequence check, through the bindings: two probes (or a
restarted one) during a shot are a fault; a probe restarted between shots is not."""

from __future__ import annotations

import retherm as rt


def run(engine, seqs_per_step, t0_us=0):
    g = rt.EngineConfig.Paper().calibration.grueneisen
    out = None
    for k, seqs in enumerate(seqs_per_step, start=1):
        for j, seq in enumerate(seqs):
            engine.PushOaSample(rt.OaSample(seq, g.Gamma(20.0), 1.0, t0_us + (k - 1) * 1000 + 300 * (j + 1)))
        out = engine.Step(t0_us + k * 1000)
    return out


def test_sequence_going_back_during_a_shot_is_a_fault():
    e = rt.Engine(rt.EngineConfig.Paper())
    assert e.StartShot(rt.ShotRequest(1, 30.0, 50.0), 0)
    steps = [[3 * k, 3 * k + 1, 3 * k + 2] for k in range(6)] + [[18, 2, 19]]  # a second probe at seq 2
    out = run(e, steps)
    assert out.state == rt.EngineState.kFault and out.power_mw == 0.0
    assert e.fault() == rt.Fault.kOaSequence
    assert "went from 18 to 2" in e.fault_reason()


def test_probe_restarted_between_shots_is_fine():
    e = rt.Engine(rt.EngineConfig.Paper())
    assert e.StartShot(rt.ShotRequest(1, 30.0, 5.0), 0)
    out = run(e, [[3 * k, 3 * k + 1, 3 * k + 2] for k in range(12)])
    assert out.state == rt.EngineState.kDone
    assert e.StartShot(rt.ShotRequest(2, 30.0, 5.0), 20_000)
    out = run(e, [[3 * k, 3 * k + 1, 3 * k + 2] for k in range(12)], t0_us=20_000)  # counter from 0 again
    assert out.state == rt.EngineState.kDone and e.fault() == rt.Fault.kNone
