#!/usr/bin/env python3
"""Writes the seed corpus of the fuzz targets (tests/fuzz/corpus/): valid
message streams for fuzz_engine_messages (a calibrated shot, requests,
commands, foreign and malformed packets) and the shipped configs for
fuzz_config. Run from the repository root with the project's interpreter
after `make build`; the corpus is kept in the repository."""

from __future__ import annotations

import math
import struct
import sys
from pathlib import Path

from retherm.aom_command_t import aom_command_t
from retherm.engine_command_t import engine_command_t
from retherm.engine_status_t import engine_status_t
from retherm.oa_sample_t import oa_sample_t
from retherm.shot_request_t import shot_request_t

ROOT = Path(__file__).resolve().parent / "corpus"


def record(channel: int, payload: bytes) -> bytes:
    return bytes([channel]) + struct.pack("<H", len(payload)) + payload


def oa(seq: int, temperature_c: float) -> bytes:
    m = oa_sample_t()
    m.utime, m.seq, m.pulse_energy_uj = 1000 + seq * 333, seq, 1.0
    m.amplitude = 0.0043 + 0.0053 * temperature_c
    return record(0, m.encode())


def nan_sample(seq: int) -> bytes:
    m = oa_sample_t()
    m.seq, m.amplitude, m.pulse_energy_uj = seq, math.nan, 1.0
    return m.encode()


def tick(us: int) -> bytes:
    return record(5, bytes([max(1, us // 37)]))


def shot_stream(n_ms: int, heat_c_per_ms: float, start_seq: int = 0) -> bytes:
    out, t = b"", 20.0
    for k in range(n_ms):
        for j in range(3):
            out += oa(start_seq + 3 * k + j, t)
            out += tick(333)
        t += heat_c_per_ms if k >= 3 else 0.0
    return out


def main() -> int:
    msgs = ROOT / "fuzz_engine_messages"
    cfgs = ROOT / "fuzz_config"
    msgs.mkdir(parents=True, exist_ok=True)
    cfgs.mkdir(parents=True, exist_ok=True)
    req = shot_request_t()
    req.shot_id, req.aim_c, req.duration_ms = 9, 45.0, 50.0
    abort, reset = engine_command_t(), engine_command_t()
    abort.command, reset.command = engine_command_t.COMMAND_ABORT, engine_command_t.COMMAND_RESET
    aom = aom_command_t()
    aom.source_id, aom.power_mw, aom.drive_level, aom.state = 7, 100.0, 0.7, 2
    status = engine_status_t()
    status.fault_reason = "no OA sample for 2.5 ms"
    seeds = {
        "shot": shot_stream(40, 0.5),
        "shot_then_abort_reset_request": shot_stream(10, 0.5)
        + record(2, abort.encode())
        + record(2, reset.encode())
        + record(1, req.encode())
        + shot_stream(10, 0.5, 30),
        "lost_pulses": b"".join(oa(s, 20.0) + tick(333) for s in range(60) if s % 3 != 2),
        "sequence_back": shot_stream(8, 0.5) + oa(3, 25.0),
        "foreign_aom_and_status": shot_stream(6, 0.5) + record(3, aom.encode()) + record(4, status.encode()),
        "nan_sample": shot_stream(6, 0.5) + record(0, nan_sample(18)),
        "overheat": shot_stream(20, 3.0),
        "malformed_status": record(4, status.encode()[:35] + struct.pack(">i", 0) + status.encode()[39:]),
        "silence": shot_stream(5, 0.5) + tick(9000),
    }
    for name, data in seeds.items():
        (msgs / name).write_bytes(data)
    repo = Path(__file__).resolve().parents[2]
    for toml in sorted((repo / "config").glob("*.toml")):
        (cfgs / toml.name).write_bytes(toml.read_bytes())
    (cfgs / "empty.toml").write_bytes(b"")
    print(f"wrote {len(seeds)} message seeds and {len(list(cfgs.iterdir()))} config seeds under {ROOT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
