"""Drop accounting for the recorder: received against sent, from our JSON messages' ``seq``.

Every JSON ``std_msgs/String`` message of this package carries ``seq``, a per-publisher counter
from 0 (docs/interfaces.md). From the raw CDR bytes (no deserialization) the counter shows how
many the publisher sent; a counter that goes back starts a new segment (a restarted publisher).
One publisher per topic is assumed; topics without ``seq`` report received counts only.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

_SEQ = re.compile(rb'"seq"\s*:\s*(\d+)')


def sequence_number(cdr: bytes) -> int | None:
    """Return the ``seq`` of a CDR-encoded std_msgs/String holding our JSON, else None."""
    m = _SEQ.search(cdr, 8, 8 + 64) or _SEQ.search(cdr)
    return int(m.group(1)) if m else None


@dataclass
class SequenceCounter:
    """Counts received messages and, from ``seq``, how many were sent.

    ``sent`` counts from 0 (the publisher's first message), so messages published before the
    recorder subscribed count as missing too; ``before_first`` says how many of those there
    were (the ``seq`` of the first message received).
    """

    received: int = 0
    with_seq: int = 0
    before_first: int = 0
    _done_segments: int = 0
    _last: int | None = None

    def add(self, seq: int | None) -> None:
        """Count one received message with its ``seq`` (None when it has none)."""
        self.received += 1
        if seq is None:
            return
        self.with_seq += 1
        if self._last is None:
            self.before_first = seq
        elif seq <= self._last:
            self._done_segments += self._last + 1
        self._last = seq

    @property
    def sent(self) -> int | None:
        """Messages the publisher sent up to the last one received (None without ``seq``)."""
        if self._last is None:
            return None
        return self._done_segments + self._last + 1

    @property
    def missing(self) -> int:
        """Sent but not received (0 when unknown)."""
        sent = self.sent
        return 0 if sent is None else max(sent - self.with_seq, 0)
