"""Record a lander SafetyModel (Omega and Psi) on the PyBullet lander, for demos and tests.

Runs the nominal policy (the heuristic by default) for some episodes on ``PyBulletLander``,
with random shoves so the recording also sees the lander off course, and counts every
transition into Omega over the sign classes Sigma (2 x 8 + 1). Psi holds every visited state.
L is LunarLander-v3's observation box; Z is left as L, because the supervisor narrows it to the
paper's |x| <= lambda by its ``safe_low``/``safe_high`` parameters (a lambda sweep needs no new
model).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from selfstab_ros.core.metrics import Metric
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.state_changes import SignStateChanges
from selfstab_ros.worlds import lander_model as lm
from selfstab_ros.worlds.heuristic_lander import heuristic_action
from sim_bridge.worlds.bullet import direct_client
from sim_bridge.worlds.pybullet_lander import PyBulletLander


def record_lander_model(episodes: int = 20, *, seed: int = 0, perturb_prob: float = 0.02,
                        max_steps: int = 1000, dead_band: float = 1e-4,
                        policy: Callable[[np.ndarray], int] = heuristic_action,
                        progress: Callable[[int, int], None] | None = None) -> SafetyModel:
    """Return a model recorded over ``episodes`` seeded episodes (see the module docstring)."""
    client = direct_client()
    world = PyBulletLander(client)
    rng = np.random.default_rng([seed, 7])
    states, actions, nexts = [], [], []
    try:
        for episode in range(episodes):
            state = world.reset(seed=seed * 100_003 + episode)
            for _ in range(max_steps):
                action = int(policy(state))
                result = world.step(action)
                nxt = result.state
                states.append(state)
                actions.append(action)
                nexts.append(nxt)
                if result.terminated:
                    break
                state = nxt
                if rng.random() < perturb_prob:
                    state = world.perturb(rng, {'kind': 'shove'}).after
            if progress is not None:
                progress(episode + 1, episodes)
    finally:
        world.close()
        client.disconnect()
    s, s2 = np.asarray(states), np.asarray(nexts)
    step = np.maximum(np.mean(np.abs(s2 - s), axis=0), 1e-6)
    changes = SignStateChanges.for_attributes(lm.STATE_NAMES, dead_band=dead_band,
                                              step=tuple(float(v) for v in step))
    bounds = Box.from_bounds(np.nextafter(lm.OBS_LOW, -np.inf), np.nextafter(lm.OBS_HIGH, np.inf))
    model = SafetyModel.empty(lm.ACTIONS, bounds, bounds, Metric.named('manhattan'), changes,
                              state_names=lm.STATE_NAMES, deduplicate=False)
    for a, b, c in zip(s, actions, s2):
        model.observe(a, b, c)
    model.metadata = {'recorded_on': 'pybullet_lander', 'policy': getattr(policy, '__name__', ''),
                      'episodes': episodes, 'seed': seed, 'transitions': len(actions)}
    return model
