"""No packet may end the engine or the laser bridge: malformed, truncated,
oversized and foreign packets on every channel, including crafted ones with
the right type fingerprint, are counted and dropped while a shot runs on."""

from __future__ import annotations

import random
import struct
import time

import lcm
import pytest
from retherm.aom_command_t import aom_command_t
from retherm.engine_command_t import engine_command_t
from retherm.engine_status_t import engine_status_t
from retherm.oa_sample_t import oa_sample_t
from retherm.processes import ProcessGroup
from retherm.shot_request_t import shot_request_t
from retherm.transport import AOM_COMMAND, ENGINE_COMMAND, ENGINE_STATUS, OA_SAMPLE, SHOT_REQUEST, EngineClient
from witnessed import shot

pytestmark = pytest.mark.lcm

# The engine's channels and their types (the plant listens to AOM_COMMAND).
CHANNELS = {
    OA_SAMPLE: oa_sample_t,
    SHOT_REQUEST: shot_request_t,
    ENGINE_COMMAND: engine_command_t,
    AOM_COMMAND: aom_command_t,
    ENGINE_STATUS: engine_status_t,
}


def status_with_empty_string_length() -> bytes:
    """A valid engine_status_t whose fault_reason length field is 0: the
    generated C++ decoder throws std::length_error on it."""
    m = engine_status_t()
    m.fault_reason = ""
    m.source_id = 12345
    b = bytearray(m.encode())
    offset = 8 + 8 + 8 + 1 + 8 + 2  # fingerprint, utime, source_id, state, shot_id, fault
    assert struct.unpack(">i", b[offset : offset + 4])[0] == 1  # "" is encoded with its NUL
    b[offset : offset + 4] = struct.pack(">i", 0)
    return bytes(b)


def malformed_packets(rng: random.Random):
    """(channel, bytes) pairs none of which is exactly one valid message."""
    out = []
    bad_status = status_with_empty_string_length()
    for _ in range(50):
        out.append((ENGINE_STATUS, bad_status))
    for channel, cls in CHANNELS.items():
        valid = cls().encode()
        fp = valid[:8]
        for _ in range(100):
            n = rng.randrange(0, 300)
            if n == len(valid) - 8:
                n += 1
            out.append((channel, fp + rng.randbytes(n)))  # right fingerprint, random body
        out.append((channel, valid[: len(valid) // 2]))  # truncated
        out.append((channel, valid[:7]))  # shorter than a fingerprint
        out.append((channel, valid + b"\x00" * 17))  # oversized: trailing bytes
        out.append((channel, rng.randbytes(64)))  # another fingerprint
        out.append((channel, b""))
    # A string or array length field set to a huge or negative count.
    for length in (-1, -(2**31), 2**31 - 1, 0x7FFFFFF0):
        b = bytearray(status_with_empty_string_length())
        b[35:39] = struct.pack(">i", length)
        out.append((ENGINE_STATUS, bytes(b)))
    rng.shuffle(out)
    return out


def test_malformed_packets_on_every_channel_leave_engine_and_plant_running(
    build_dir, lcm_url, tmp_path, config, witness
):
    rng = random.Random(7)
    packets = malformed_packets(rng)
    with ProcessGroup(tmp_path) as group:
        engine = group.start_engine(config, lcm_url, extra=["--status-hz", "50"])
        plant = group.start_plant(20.0, 0.553, lcm_url)
        client = EngineClient(lcm_url)
        client.wait_for_status(5.0)
        time.sleep(0.2)
        attacker = lcm.LCM(lcm_url)
        sid = client.request_shot(40.0, duration_ms=150.0)
        client.spin(0.01)
        for i, (channel, data) in enumerate(packets):  # during the shot
            attacker.publish(channel, data)
            if i % 50 == 0:
                client.spin(0.002)
        result = client.wait_result(sid, 5.0)
        client.spin(0.2)
        status = client.status
        assert engine.popen.poll() is None and plant.popen.poll() is None
        # And it goes on treating.
        client.reset()
        time.sleep(0.2)
        second = shot(witness, client, 40.0, 50.0)
        codes = group.close()
    logs = {p.stem: p.read_text() for p in tmp_path.glob("*.log")}
    assert codes == {"plant": 0, "engine": 0}, logs
    assert result is not None and result.outcome == result.OUTCOME_DONE, result.reason if result else None
    assert second.outcome == "DONE", second.reason
    # Counted: all of them unless the loopback socket dropped some under load.
    engine_channels = sum(1 for c, _ in packets)
    assert 0.5 * engine_channels <= status.undecodable <= engine_channels
    assert 0.0 < client.max_power_by_source[status.source_id] <= 120.0  # the engine's own commands
    assert "did not decode" in logs["plant"]
