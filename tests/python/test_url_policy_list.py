"""The LCM URL policy in Python (retherm.transport.check_lcm_url) on the shared list.

tests/data/lcm_urls.txt is also run through the C++ CheckLcmUrl
(tests/cpp/lcm_url_policy_test.cc): both must give every line's verdict, and
each refusal must say the line's reason.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

import pytest
from retherm.transport import DEFAULT_LCM_URL, check_lcm_url

LIST = Path(__file__).resolve().parents[1] / "data" / "lcm_urls.txt"


class Case(NamedTuple):
    line: int
    verdict: str  # ok, bad or memq
    url: str
    reason: str  # "-" for an allowed URL
    why: str

    def __str__(self) -> str:
        return f"{LIST.name}:{self.line} ({self.why})"


def unescape(token: str) -> str:
    r"""The URL token with its escapes resolved: \xHH, \\ and <empty> (see the file's header)."""
    if token == "<empty>":
        return ""
    return re.sub(r"\\\\|\\x([0-9a-fA-F]{2})", lambda m: chr(int(m[1], 16)) if m[1] else "\\", token)


def read_cases() -> list[Case]:
    cases = []
    for n, text in enumerate(LIST.read_text(encoding="utf-8").splitlines(), start=1):
        if not text.strip() or text.strip().startswith("#"):
            continue
        body, _, why = text.partition(" # ")
        verdict, url, *reason = body.split(None, 2)
        cases.append(Case(n, verdict, unescape(url), " ".join(reason).strip(), why.strip()))
    return cases


CASES = read_cases()


def test_the_list_is_well_formed():
    assert len(CASES) >= 60
    for c in CASES:
        assert c.verdict in ("ok", "bad", "memq"), c
        assert c.reason, c
        assert (c.reason == "-") == (c.verdict == "ok"), c
        assert c.why, f"{c}: every case says why"


@pytest.mark.parametrize("case", CASES, ids=str)
def test_every_line_gets_its_verdict_and_reason(case):
    if case.verdict == "ok":
        assert check_lcm_url(case.url) == case.url
        assert check_lcm_url(case.url, allow_memq=True) == case.url
        return
    with pytest.raises(ValueError) as strict:
        check_lcm_url(case.url)
    assert case.reason in str(strict.value), case
    if case.verdict == "memq":
        assert check_lcm_url(case.url, allow_memq=True) == case.url
    else:
        with pytest.raises(ValueError) as with_memq:
            check_lcm_url(case.url, allow_memq=True)
        assert str(with_memq.value) == str(strict.value), case


def test_the_default_is_allowed_and_a_refusal_quotes_the_url():
    assert check_lcm_url(DEFAULT_LCM_URL) == DEFAULT_LCM_URL
    with pytest.raises(ValueError) as e:
        check_lcm_url("udpm://239.255.76.67:7667?ttl=1")
    assert str(e.value) == (
        "LCM URL 'udpm://239.255.76.67:7667?ttl=1' must set ttl=0 so that no packet leaves this host"
    )


def test_free_lcm_url_draws_a_free_port_outside_the_ephemeral_range():
    """A port in the kernel's ephemeral range may be held by any LCM publisher's send socket; one held by a
    socket that does not share it is never drawn (CI, 2026-12-25: 'bind: Address already in use')."""
    import socket

    from retherm import transport

    lo, hi = transport._ephemeral_range()
    held = []
    try:
        for port in range(transport.FREE_PORT_RANGE[0], transport.FREE_PORT_RANGE[0] + 200):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # no SO_REUSEADDR: as an ephemeral socket
            try:
                s.bind(("0.0.0.0", port))
                held.append(s)
            except OSError:
                s.close()
        held_ports = {s.getsockname()[1] for s in held}
        for _ in range(300):
            url = transport.free_lcm_url()
            port = int(url.split(":")[2].split("?")[0])
            assert url == transport.check_lcm_url(url)
            assert not lo <= port <= hi and port not in held_ports, url
    finally:
        for s in held:
            s.close()


def test_a_listener_asks_for_a_larger_receive_buffer_and_the_url_stays_within_the_policy():
    from retherm.transport import RECV_BUF_BYTES, check_lcm_url, with_recv_buf

    url = "udpm://239.255.76.67:7667?ttl=0"
    assert with_recv_buf(url) == f"{url}&recv_buf_size={RECV_BUF_BYTES}" == check_lcm_url(with_recv_buf(url))
    assert with_recv_buf(f"{url}&recv_buf_size=65536") == f"{url}&recv_buf_size=65536"  # the user's own kept
    assert with_recv_buf("memq://") == "memq://"  # in-process: no socket
