"""Keeping the nominal only while it is predicted to make progress."""
import numpy as np

from selfstab_ros.core.strategies.plan import PlanStrategy
from selfstab_ros.worlds.holonomic import STOP

from .test_planner import HOLONOMIC

#: just outside Z (|x| <= 1) and standing still: a nominal ``stop`` hovers outside for ever
HOVERING = np.array([1.2, 0.0, 0.0, 0.0])
ETA = np.array([1.0, 0.0, 0.0, 0.0])


def _hover(**options):
    _, model, store = HOLONOMIC
    plan = PlanStrategy(model, transitions=store, horizon=2, hold=3, **options)
    return plan, plan.choose_with_nominal(HOVERING, ETA, STOP)


def test_a_hovering_nominal_is_kept_by_a_large_margin_but_not_without_progress():
    plan, nudge = _hover(nominal_margin=10.0, nominal_rollout='plan')
    assert nudge.keeps_nominal
    _, nudge = _hover(nominal_margin=10.0, nominal_rollout='behaviour')
    assert nudge.keeps_nominal
    # its own rollout is predicted to stay outside, no closer than now
    plan, nudge = _hover(nominal_margin=10.0, nominal_rollout='behaviour',
                         nominal_progress=True)
    assert not nudge.keeps_nominal and nudge.action != STOP
    assert not plan.last_plan.kept_nominal
