"""The recorder's adaptive QoS, pure: what to request from a topic's publishers, and its counts.

Like ``ros2 bag record``: a subscription is reliable only if every publisher is, and
transient-local only if every publisher is; with no publisher yet, reliable and volatile. When a
publisher appears that the subscription cannot match (a reliable subscription and a best-effort
publisher, a transient-local one and a volatile publisher) the subscription is made again; a
working subscription is never upgraded. :class:`AdaptiveQos` keeps the per-topic counts the
recorder reports (incompatible-QoS events, re-subscriptions). Policies are rosbag2's lower-case
names (``reliable``, ``best_effort``, ``volatile``, ``transient_local``); the node converts.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Policies:
    """The reliability and durability of a subscription or a publisher."""

    reliability: str = 'reliable'
    durability: str = 'volatile'

    @property
    def text(self) -> str:
        """``reliability/durability``, as the recorder logs and reports it."""
        return f'{self.reliability}/{self.durability}'


def requested(offered: Iterable[Policies]) -> Policies:
    """Return the policies to subscribe with, given the publishers' offered ones."""
    pubs = list(offered)
    reliable = not pubs or all(p.reliability == 'reliable' for p in pubs)
    durable = bool(pubs) and all(p.durability == 'transient_local' for p in pubs)
    return Policies('reliable' if reliable else 'best_effort',
                    'transient_local' if durable else 'volatile')


def cannot_match(have: Policies, want: Policies) -> bool:
    """Whether a subscription with ``have`` misses a publisher that calls for ``want``."""
    return ((have.reliability == 'reliable' and want.reliability != 'reliable')
            or (have.durability == 'transient_local' and want.durability != 'transient_local'))


@dataclass
class AdaptiveQos:
    """Per-topic book-keeping of QoS adaptation (topic names are the resolved ones)."""

    incompatible: dict[str, int] = field(default_factory=dict)
    resubscribed: dict[str, int] = field(default_factory=dict)

    def on_incompatible(self, topic: str, count_change: int = 1) -> None:
        """Count an incompatible-QoS event (at least one) of ``topic``'s subscription."""
        self.incompatible[topic] = self.incompatible.get(topic, 0) + max(int(count_change), 1)

    def adapt(self, topic: str, have: Policies, offered: Iterable[Policies]) -> Policies | None:
        """Return the policies to re-subscribe ``topic`` with, or None to keep it (counted)."""
        want = requested(offered)
        if want == have or not cannot_match(have, want):
            return None
        self.resubscribed[topic] = self.resubscribed.get(topic, 0) + 1
        return want
