"""Excursions out of the safe set Z: one definition for the bridge, the experiments and the demo.

An *excursion* starts at the first legitimate state (in L) that fails Z. It ends

* ``recovered`` at the first later state in Z;
* ``left`` at the first later state outside L;
* ``superseded`` at a state that a new perturbation produced (a push during an excursion: a new
  excursion starts at that state if it is legitimate and outside Z);
* ``episode_end`` when the episode ends first.

Its ``steps`` are the states it spent outside Z (in L), so a recovered excursion's ``steps`` is its
recovery time in control steps: the state outside Z at step t, back in Z at t + steps. Its
``extent`` is d_Z of its first state when a distance is given.

The tracker is pure and step-wise (``observe`` each state, ``finish`` at the episode's end), so
the PyBullet bridge, the lander evaluation and the maze experiment count the same thing.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Predicate = Callable[[FloatArray], bool]
Ended = Literal['recovered', 'left', 'superseded', 'episode_end']


@dataclass(frozen=True)
class Excursion:
    """One stay outside Z.

    Attributes:
        start: index (0-based, in observed states) of its first state outside Z.
        steps: states it spent outside Z (its recovery time when recovered).
        ended: how it ended: ``recovered``, ``left``, ``superseded`` or ``episode_end``.
        extent: d_Z of its first state (``nan`` without a distance).
        perturbed: it began at a state a perturbation produced.

    """

    start: int
    steps: int
    ended: Ended
    extent: float = math.nan
    perturbed: bool = False

    @property
    def recovered(self) -> bool:
        """Return whether Z held again before anything else ended it."""
        return self.ended == 'recovered'

    def as_dict(self) -> dict[str, Any]:
        """Return the JSON-ready report (the bridge's ``episode_result`` entries)."""
        return {'start': self.start, 'extent': self.extent, 'steps': self.steps,
                'ended': self.ended, 'recovered': self.recovered, 'perturbed': self.perturbed}

    @classmethod
    def from_dict(cls, report: dict[str, Any]) -> Excursion:
        """Return the excursion an :meth:`as_dict` report (e.g. read from JSON) describes.

        Raises:
            KeyError, TypeError, ValueError: the report lacks a field or holds a wrong value.

        """
        ended = str(report['ended'])
        if ended not in ('recovered', 'left', 'superseded', 'episode_end'):
            raise ValueError(f'excursion ended {ended!r}: not a known ending')
        return cls(int(report['start']), int(report['steps']), ended,  # type: ignore[arg-type]
                   float(report['extent']), bool(report['perturbed']))


@dataclass
class ExcursionTracker:
    """Count excursions from a stream of states (see the module docstring for the definition).

    Args:
        is_safe: the predicate of Z.
        is_legitimate: the predicate of L (every state is legitimate when omitted).
        distance: d_Z, for each excursion's ``extent`` (``nan`` when omitted).

    """

    is_safe: Predicate
    is_legitimate: Predicate | None = None
    distance: Callable[[FloatArray], float] | None = None
    excursions: list[Excursion] = field(default_factory=list)
    _index: int = 0
    _open: tuple[int, float, bool] | None = None  # start, extent, perturbed
    _steps: int = 0

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        self.excursions = []
        self._index = 0
        self._open = None
        self._steps = 0

    @property
    def outside(self) -> bool:
        """Return whether an excursion is open (the last state was in L and outside Z)."""
        return self._open is not None

    def observe(self, state: Sequence[float] | FloatArray, *, perturbed: bool = False
                ) -> Excursion | None:
        """Take the next state; return the excursion it ended, if any.

        ``perturbed``: this state is the result of a perturbation (it supersedes an open
        excursion).
        """
        s = np.asarray(state, dtype=np.float64)
        legit = True if self.is_legitimate is None else bool(self.is_legitimate(s))
        safe = legit and bool(self.is_safe(s))
        closed: Excursion | None = None
        if self._open is not None:
            if perturbed:
                closed = self._close('superseded')
            elif safe:
                closed = self._close('recovered')
            elif not legit:
                closed = self._close('left')
            else:
                self._steps += 1
        if self._open is None and legit and not safe:
            extent = math.nan if self.distance is None else float(self.distance(s))
            self._open = (self._index, extent, perturbed)
            self._steps = 1
        self._index += 1
        return closed

    def finish(self) -> Excursion | None:
        """End the episode: close an open excursion as ``episode_end`` and return it."""
        return self._close('episode_end') if self._open is not None else None

    def _close(self, ended: Ended) -> Excursion:
        if self._open is None:  # callers check
            raise RuntimeError('no open excursion')
        start, extent, perturbed = self._open
        exc = Excursion(start, self._steps, ended, extent, perturbed)
        self.excursions.append(exc)
        self._open = None
        self._steps = 0
        return exc


def excursions_of(states: Iterable[Sequence[float] | FloatArray], is_safe: Predicate,
                  is_legitimate: Predicate | None = None,
                  distance: Callable[[FloatArray], float] | None = None) -> list[Excursion]:
    """Return the excursions of one finished episode's states."""
    tracker = ExcursionTracker(is_safe, is_legitimate, distance)
    for s in states:
        tracker.observe(s)
    tracker.finish()
    return tracker.excursions


@dataclass(frozen=True)
class ExcursionStats:
    """Totals over many excursions.

    Attributes:
        count: excursions.
        recovered: those that ended ``recovered``.
        mean_steps: mean ``steps`` over all of them (``nan`` when there are none).
        p95_steps: 95th percentile of ``steps`` (``nan`` when there are none).
        mean_recovery: mean ``steps`` of the recovered ones (``nan`` when there are none).

    """

    count: int
    recovered: int
    mean_steps: float
    p95_steps: float
    mean_recovery: float

    @property
    def recovered_share(self) -> float:
        """Return recovered / count (1.0 when there was no excursion: nothing to bring back)."""
        return self.recovered / self.count if self.count else 1.0


def summarize(excursions: Iterable[Excursion]) -> ExcursionStats:
    """Return the totals of ``excursions``."""
    items = list(excursions)
    steps = np.asarray([e.steps for e in items], dtype=np.float64)
    rec = np.asarray([e.steps for e in items if e.recovered], dtype=np.float64)
    return ExcursionStats(
        count=len(items), recovered=int(rec.size),
        mean_steps=float(steps.mean()) if steps.size else math.nan,
        p95_steps=float(np.percentile(steps, 95)) if steps.size else math.nan,
        mean_recovery=float(rec.mean()) if rec.size else math.nan)
