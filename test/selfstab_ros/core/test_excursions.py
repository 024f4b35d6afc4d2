"""The one excursion definition (core/excursions.py), on hand-written state streams."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from selfstab_ros.core.excursions import Excursion, ExcursionTracker, excursions_of, summarize


def _safe(s: np.ndarray) -> bool:
    return abs(float(s[0])) <= 1.0


def _legit(s: np.ndarray) -> bool:
    return abs(float(s[0])) <= 5.0


def _xs(*values: float) -> list[list[float]]:
    return [[v] for v in values]


def test_recovered_steps_are_the_states_outside() -> None:
    exc = excursions_of(_xs(0, 2, 3, 2, 0, 0), _safe, _legit, lambda s: abs(s[0]) - 1)
    assert [(e.start, e.steps, e.ended, e.extent) for e in exc] == [(1, 3, 'recovered', 1.0)]
    assert exc[0].recovered


def test_leaving_l_and_episode_end() -> None:
    exc = excursions_of(_xs(2, 9, 0, 3, 3), _safe, _legit)
    assert [(e.start, e.steps, e.ended) for e in exc] == [(0, 1, 'left'), (3, 2, 'episode_end')]
    assert math.isnan(exc[0].extent)


def test_a_push_supersedes_and_starts_anew() -> None:
    t = ExcursionTracker(_safe, _legit)
    for x, pushed in [(0, False), (2, True), (2, False), (3, True), (0, False)]:
        t.observe([x], perturbed=pushed)
    assert t.finish() is None
    assert [(e.start, e.steps, e.ended, e.perturbed) for e in t.excursions] == [
        (1, 2, 'superseded', True), (3, 1, 'recovered', True)]


def test_summary() -> None:
    stats = summarize(excursions_of(_xs(2, 0, 2, 2, 0, 2), _safe))
    assert (stats.count, stats.recovered) == (3, 2)
    assert stats.mean_recovery == 1.5 and stats.recovered_share == 2 / 3
    assert summarize([]).recovered_share == 1.0 and math.isnan(summarize([]).mean_steps)


@given(st.lists(st.floats(-6, 6), max_size=60))
def test_steps_add_up_to_the_states_outside_z_in_l(xs: list[float]) -> None:
    exc = excursions_of(_xs(*xs), _safe, _legit)
    outside = sum(1 for x in xs if 1.0 < abs(x) <= 5.0)
    assert sum(e.steps for e in exc) == outside
    assert all(e.steps >= 1 for e in exc)


def test_reports_round_trip_through_json() -> None:
    exc = excursions_of(_xs(0, 2, 3, 9, 2, 0, 3), _safe, _legit, lambda s: abs(s[0]) - 1)
    back = [Excursion.from_dict(json.loads(json.dumps(e.as_dict()))) for e in exc]
    assert back == exc and [e.ended for e in back] == ['left', 'recovered', 'episode_end']
    with pytest.raises(ValueError, match='not a known ending'):
        Excursion.from_dict({**exc[0].as_dict(), 'ended': 'exploded'})
