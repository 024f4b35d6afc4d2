"""The sim bridge's parameters and setup without ROS: parameters -> world -> ``Session``.

What :class:`sim_bridge.bridge_node.SimBridgeNode` builds when it is configured, as plain
functions, so that the in-process twin of the deployed graph (:mod:`sim_bridge.twin`) builds
the very same world and session from the very same parameter values (no rclpy here).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.paramspec import ParamSpec, QosDefault, qos_specs, values_from_flat
from sim_bridge.session import Session, SessionParams, grid_regions, lander_regions
from sim_bridge.worlds.pybullet_grid import PERTURB_KINDS

WORLDS = ('maze', 'lander')
#: world -> (default rate_hz, default max_steps)
DEFAULTS = {'maze': (10.0, 200), 'lander': (50.0, 1000)}
_BIG = 10**9
#: The topics with configurable QoS (``qos.<topic>.*``) and their defaults.
QOS_TOPICS = {'state': QosDefault(10), 'cmd': QosDefault(10), 'perturbations': QosDefault(100),
              'episodes': QosDefault(100), 'clock': QosDefault(10)}

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('autostart', True, 'configure (connect PyBullet, build the world) on the first '
              'spin; false: only when configure() is called', True),
    ParamSpec('world', 'maze', 'maze (the grid robot) or lander', True, choices=WORLDS),
    ParamSpec('layout', 'open', 'maze layout name (config/maze_<name>.txt) or path', True),
    ParamSpec('lockstep', True, 'step when the command answering the last state arrives (else '
              'at rate_hz)', True),
    ParamSpec('rate_hz', 0.0, 'fixed stepping rate; 0: the world default (maze 10, lander 50)',
              True, 0.0, 1000.0),
    ParamSpec('perturb_prob', 0.05, 'probability of a random perturbation after each step',
              low=0.0, high=1.0),
    ParamSpec('perturb_kind', 'impulse', 'maze: impulse (slides, walls stop it) or '
              'displacement', True, choices=PERTURB_KINDS),
    ParamSpec('perturb_max', 6, 'maze: a perturbation pushes 1..perturb_max cells', True, 1,
              100),
    ParamSpec('max_steps', 0, 'episode step limit (outcome timeout); 0: the world default '
              '(maze 200, lander 1000)', True, 0, _BIG),
    ParamSpec('max_episodes', 0, 'stop stepping after this many episodes; 0: never', low=0,
              high=_BIG),
    ParamSpec('seed', 0, 'seeds start states, physics noise and perturbations', True, 0,
              2**31 - 1),
    ParamSpec('safe_x', 0.4, 'lander: lambda of the safety constraint |x| <= lambda, for '
              'extents and recoveries', True, 1e-6, 0.999999),
    ParamSpec('cmd_timeout', 5.0, 'lockstep: republish the state when no command came for '
              'this long (s)', low=0.01, high=3600.0),
    ParamSpec('wait_for_subscribers', 1, 'publish the first state once state has this many '
              'subscribers and cmd a publisher', True, 0, 100),
    ParamSpec('start_delay', 0.5, 'then wait this long (s) more, so every node has matched '
              'every topic', True, 0.0, 60.0),
    ParamSpec('start_on_cmd', 1.0, 'lockstep: when commands already come before the first '
              'state (a supervisor stopping the robot until it has a state), publish the first '
              'state right after one, waiting at most this long (s); 0: on the timer', True,
              0.0, 60.0),
    ParamSpec('perturb_at_step', 0, 'also perturb every episode after this step, as the '
              'demand_* parameters say; 0: never', low=0, high=_BIG),
    ParamSpec('demand_direction', -1, 'maze ~/perturb: direction N S E W = 0..3; -1 random',
              low=-1, high=3),
    ParamSpec('demand_cells', 0, 'maze ~/perturb: cells to push; 0 random', low=0, high=1000),
    ParamSpec('demand_impulse', 0.0, 'lander ~/perturb: lateral impulse (N s, signed); 0 '
              'random', low=-1000.0, high=1000.0),
    ParamSpec('publish_clock', True, 'publish /clock (sim time)', True),
    *qos_specs(QOS_TOPICS),
)
_NOT_BRIDGE = ('autostart',)


@dataclass(frozen=True)
class BridgeParams:
    """The bridge's parameters, typed (see ``PARAMETERS`` for their meaning; QoS aside)."""

    world: str
    layout: str
    lockstep: bool
    rate_hz: float
    perturb_prob: float
    perturb_kind: str
    perturb_max: int
    max_steps: int
    max_episodes: int
    seed: int
    safe_x: float
    cmd_timeout: float
    wait_for_subscribers: int
    start_delay: float
    start_on_cmd: float
    perturb_at_step: int
    demand_direction: int
    demand_cells: int
    demand_impulse: float
    publish_clock: bool

    def __post_init__(self) -> None:
        if self.world not in WORLDS:
            raise ConfigError(f'world must be one of {WORLDS}, got {self.world!r}')

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> BridgeParams:
        """Build from ``{name: value}`` (extra names, the QoS ones, are ignored)."""
        return cls(**{k: values[k] for k in cls.__dataclass_fields__})


def make_world(params: BridgeParams, client: Any) -> tuple[Any, Any]:
    """Build the world and its safety regions from the parameters."""
    if params.world == 'maze':
        from selfstab_ros.worlds import maze
        from sim_bridge.worlds.pybullet_grid import GridParams, PyBulletGrid

        layout = maze.load_layout(params.layout)
        world: Any = PyBulletGrid(client, layout, GridParams(
            perturb_kind=params.perturb_kind, perturb_max=params.perturb_max))
        return world, grid_regions(layout.rows, layout.cols, layout.safe_low, layout.safe_high)
    from sim_bridge.worlds.pybullet_lander import PyBulletLander

    return PyBulletLander(client), lander_regions(params.safe_x)


def bridge_params(overrides: dict[str, Any], source: str = 'bridge parameters') -> BridgeParams:
    """Return the parameters a bridge started with ``-p name:=value`` for ``overrides`` has.

    Raises:
        ConfigError: a value of the wrong type, out of range or not one of the choices.

    """
    return BridgeParams.from_values(values_from_flat(PARAMETERS, overrides, source))


def demand_spec(params: BridgeParams) -> dict[str, Any]:
    """Return the perturbation spec of ``~/perturb`` and the scheduled perturbation."""
    spec: dict[str, Any] = {}
    if params.world == 'maze':
        if params.demand_direction >= 0:
            spec['direction'] = params.demand_direction
        if params.demand_cells > 0:
            spec['cells'] = params.demand_cells
    elif params.demand_impulse:
        spec = {'kind': 'shove', 'impulse': params.demand_impulse}
    return spec


def make_session(params: BridgeParams, world: Any, regions: Any) -> Session:
    """Return the episode session the bridge runs ``world`` with (the perturbation scheduled)."""
    _, steps = DEFAULTS[params.world]
    session = Session(world, regions, SessionParams(params.perturb_prob,
                                                    params.max_steps or steps, params.seed))
    session.schedule(params.perturb_at_step, demand_spec(params))
    return session
