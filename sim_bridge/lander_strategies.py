"""The lander supervisor's strategies as parameter overrides (one place for the demo and tools).

Each entry is the ``-p`` values that, on top of ``config/supervisor_lander.yaml``, make the
supervisor run one strategy: ``greedy`` with nu 8 and the YAML's hysteresis 3, ``plan`` as
lander-eval's ``LANDER_PLANNER`` (the YAML's commented block), ``plan-mi`` with lander-eval's
minimal intervention (keep the nominal when it is predicted to be as good), ``shield`` as the
YAML runs it (a decision every control step, the YAML's ``shield:`` block). ``rl-only`` is the
supervisor disabled (``enabled: false``, the nominal passed through). Each is complete against
the YAML (none relies on another's values): they replace one another.
"""
from __future__ import annotations

from typing import Any

PLAN: dict[str, Any] = {
    'strategy': 'plan', 'nudge_period': 4, 'exit_hysteresis': 1, 'plan.horizon': 3,
    'plan.hold': 4, 'plan.neighbors': 32, 'plan.ridge': 0.01, 'plan.path_weight': 0.5,
    'plan.safety': ['angle:-0.4:0.4:5', 'vy:-0.6:inf:5', 'x:-0.9:0.9:50', 'y:-inf:1.2:10'],
    'plan.nominal_margin': -1.0}

OVERRIDES: dict[str, dict[str, Any]] = {
    'rl-only': {'enabled': False},
    'greedy': {'strategy': 'greedy', 'nudge_period': 8, 'exit_hysteresis': 3},
    'plan': PLAN,
    'plan-mi': {**PLAN, 'plan.nominal_margin': 0.2, 'plan.nominal_rollout': 'behaviour'},
    'shield': {'strategy': 'shield', 'nudge_period': 1, 'exit_hysteresis': 1},
}
