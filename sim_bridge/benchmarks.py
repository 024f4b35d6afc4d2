"""``selfstab bench sim``: simulated control steps per second of each PyBullet world.

Steps the worlds directly (no ROS): the grid robot on the open and the walled layout (random
actions; each action is a physics-controlled move of one cell), and the lander (the heuristic,
and random actions). Also the Gymnasium env overhead of each. Episodes restart on termination;
the reset time counts. Best of ``--repeat`` rounds, so a busy machine shows its quiet speed.
"""
from __future__ import annotations

import platform
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from selfstab_ros.commandline import Parser, positive


def _bench_world(make: Callable[[], Any], policy: Callable[[np.ndarray, Any], int], steps: int,
                 seed: int) -> tuple[float, float]:
    """Return (control steps per second, physics steps per control step)."""
    world = make()
    rng = np.random.default_rng(seed)
    state = world.reset(seed=seed)
    physics0 = getattr(world, 'physics_steps', 0)
    t0 = time.perf_counter()
    episode = 0
    for _ in range(steps):
        result = world.step(policy(state, rng))
        state = result.state
        if result.terminated:
            episode += 1
            state = world.reset(seed=seed + episode)
    took = time.perf_counter() - t0
    physics = (getattr(world, 'physics_steps', 0) - physics0) / steps
    world.close()
    world.p.disconnect()
    return steps / took, physics


def _bench_env(env_id: str, kwargs: dict[str, Any], steps: int, seed: int) -> float:
    from selfstab_ros.extras import gymnasium

    import sim_bridge.envs  # noqa: F401 -- registers the ids

    env = gymnasium.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
        if terminated or truncated:
            env.reset()
    took = time.perf_counter() - t0
    env.close()
    return steps / took


def measure(steps: int = 2000, repeat: int = 3, seed: int = 0) -> list[tuple[str, float, float]]:
    """Return (name, best steps/s, physics steps per control step) for each case."""
    from selfstab_ros.worlds.heuristic_lander import heuristic_action
    from sim_bridge.worlds.bullet import direct_client
    from sim_bridge.worlds.pybullet_grid import PyBulletGrid
    from sim_bridge.worlds.pybullet_lander import PyBulletLander

    def rand(_s: np.ndarray, rng: Any) -> int:
        return int(rng.integers(4))

    def heur(s: np.ndarray, _rng: Any) -> int:
        return heuristic_action(s)

    def grid(layout: str) -> Callable[[], Any]:
        return lambda: PyBulletGrid(direct_client(), layout)

    cases: list[tuple[str, Callable[[], Any], Callable[..., int], int]] = [
        ('grid robot, open layout, random moves', grid('open'), rand, max(steps // 4, 50)),
        ('grid robot, walls layout, random moves', grid('walls'), rand, max(steps // 4, 50)),
        ('lander, heuristic', lambda: PyBulletLander(direct_client()), heur, steps),
        ('lander, random actions', lambda: PyBulletLander(direct_client()), rand, steps),
    ]
    rows = []
    for name, make, policy, n in cases:
        best, physics = 0.0, 0.0
        for r in range(repeat):
            rate, physics = _bench_world(make, policy, n, seed + r)
            best = max(best, rate)
        rows.append((name, best, physics))
    for name, env_id, kwargs, n in (
            ('PyBulletGridEnv (gymnasium), open', 'selfstab/PyBulletGrid-v0',
             {'layout': 'open'}, max(steps // 4, 50)),
            ('PyBulletLanderEnv (gymnasium)', 'selfstab/PyBulletLander-v0', {}, steps)):
        best = max(_bench_env(env_id, kwargs, n, seed + r) for r in range(repeat))
        rows.append((name, best, float('nan')))
    return rows


def parser() -> Parser:
    """The options of ``selfstab bench sim``."""
    p = Parser('selfstab bench sim', __doc__)
    p.add_argument('--steps', type=positive, default=2000, help='lander steps per round '
                   '(the grid robot runs a quarter of it)')
    p.add_argument('--repeat', type=positive, default=3, help='rounds; the best counts')
    p.add_argument('--quick', action='store_true', help='300 steps, 1 round')
    p.add_argument('--seed', type=int, default=0, help='seed of the actions and the resets')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Print the steps/s table; return 0."""
    args = parser().parse_args(argv)
    steps, repeat = (300, 1) if args.quick else (args.steps, args.repeat)
    rows = measure(steps, repeat, args.seed)
    print(f'simulated control steps per second (best of {repeat}; {platform.processor() or "cpu"}'
          f', python {platform.python_version()})')
    print(f'| {"world":42} | {"steps/s":>9} | {"physics steps/step":>18} |')
    print(f'|{"-" * 44}|{"-" * 11}|{"-" * 20}|')
    for name, rate, physics in rows:
        phys = f'{physics:.1f}' if physics == physics else '-'
        print(f'| {name:42} | {rate:9.0f} | {phys:>18} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
