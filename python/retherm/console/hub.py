"""The console's fan-out to its pages: every message to every connected page.

Each page has a bounded queue; the event loop never waits for a page. A page
that falls so far behind that its queue fills is disconnected (its script
reconnects and gets a fresh snapshot), so a stalled browser can neither slow
the console nor make it hold an unbounded backlog.
"""

from __future__ import annotations

import asyncio
import json

#: what a page's queue holds when it was dropped for falling behind
DROPPED = None


def encode(message: dict) -> str:
    """JSON for the page; NaN is no JSON (the console sends null), so it is refused here."""
    return json.dumps(message, allow_nan=False, separators=(",", ":"))


class Hub:
    """The connected pages' queues."""

    def __init__(self, queue_size: int = 512):
        self.queue_size = queue_size
        self._pages: set[asyncio.Queue] = set()
        self.dropped_pages = 0

    def join(self) -> asyncio.Queue:
        q: asyncio.Queue = asyncio.Queue(self.queue_size)
        self._pages.add(q)
        return q

    def leave(self, q: asyncio.Queue) -> None:
        self._pages.discard(q)

    def __len__(self) -> int:
        return len(self._pages)

    def broadcast(self, message: dict) -> None:
        text = encode(message)
        for q in list(self._pages):
            if q.qsize() >= self.queue_size - 1:  # the last place is for the drop notice
                self._pages.discard(q)
                q.put_nowait(DROPPED)
                self.dropped_pages += 1
            else:
                q.put_nowait(text)
