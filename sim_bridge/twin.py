"""The in-process twin of the deployed lock-step graph: bridge -> policy -> supervisor -> bridge.

``make demo`` starts three processes per run (``sim_bridge.bridge_node`` with ``lockstep``,
``sim_bridge.policy_node``, ``selfstab_ros.ros.supervisor_node`` with ``trigger: paired``)
that talk over DDS. :func:`run` plays the same graph in one process, without rclpy or DDS, from
the very parameter values the nodes get, through the nodes' own setup code:

* the bridge: :func:`sim_bridge.bridge_params.bridge_params` (its ``PARAMETERS`` and their
  defaults), ``make_world`` and ``make_session`` (the ``Session`` with the scheduled shove);
* the policy: :func:`sim_bridge.policies.make_policy` from the policy node's parameters;
* the supervisor: its ``--params-file`` read as rclpy reads it, the ``-p`` overrides on top
  (they win, as on the command line), :func:`selfstab_ros.supervisor.params.params_from_values`,
  the model loaded as the node loads it, :func:`selfstab_ros.supervisor.prepare.build`, and the
  arbiter the node has once active (``Supervision.new_arbiter``). States and nominals go through
  the node's adapters (``state_adapter.convert``, ``read_nominal``) in the order the lock-step
  graph delivers them (state k, then the policy's nominal k), and the command value is the one
  the node publishes (``command_value``).

Like the node, the arbiter is never reset between episodes (the node does not know where an
episode ends: it sees the terminal state, answers it, then the next episode's first state).
:class:`TwinRun` holds what the graph's topics carry: the episode and perturbation reports,
the supervisor's events and, when asked, every state and command in order, so a DDS run and a
twin run can be compared step by step (:mod:`sim_bridge.parity`).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.stabilizer import Mode
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare
from selfstab_ros.supervisor.adapters import AdapterError
from selfstab_ros.supervisor.arbiter import Kind
from selfstab_ros.supervisor.prepare import Supervision
from sim_bridge.bridge_params import bridge_params, make_session, make_world
from sim_bridge.policies import PARAMETERS as POLICY_PARAMETERS
from sim_bridge.policies import STOP, make_policy
from sim_bridge.worlds.bullet import direct_client

_BAD_INPUT = (AdapterError, AttributeError, TypeError, ValueError, OverflowError)


@dataclass(frozen=True)
class GraphSetting:
    """The parameters each node of one graph gets, as the demo starts them.

    Attributes:
        bridge: the bridge's ``-p`` values (the rest: the bridge's defaults).
        policy: the policy node's ``-p`` values.
        supervisor_file: the supervisor's ``--params-file``.
        supervisor: the supervisor's ``-p`` values; they win over the file's.

    """

    bridge: Mapping[str, Any]
    policy: Mapping[str, Any]
    supervisor_file: Path
    supervisor: Mapping[str, Any] = field(default_factory=dict)

    def supervisor_values(self) -> dict[str, Any]:
        """Return the flat parameter values the supervisor node ends up with."""
        flat = supervisor_params.read_params_file(self.supervisor_file)
        flat.update(self.supervisor)
        return flat

    def with_supervisor(self, **changes: Any) -> GraphSetting:
        """Return the setting with more supervisor ``-p`` values (e.g. another strategy)."""
        return GraphSetting(self.bridge, self.policy, self.supervisor_file,
                            {**self.supervisor, **changes})

    def with_bridge(self, **changes: Any) -> GraphSetting:
        """Return the setting with more bridge ``-p`` values (e.g. fewer episodes)."""
        return GraphSetting({**self.bridge, **changes}, self.policy, self.supervisor_file,
                            self.supervisor)


def supervision(setting: GraphSetting, model: SafetyModel | None = None) -> Supervision:
    """Build what the supervisor node builds when it configures (``model``: instead of loading).

    Raises:
        ConfigError: the parameters do not fit or name no model; ModelFormatError: the model
            file is unreadable.

    """
    flat = setting.supervisor_values()
    p = supervisor_params.params_from_values(flat, str(setting.supervisor_file))
    if model is None:
        if not p.model_path:
            raise ConfigError('model_path is empty: nothing to supervise with')
        model = SafetyModel.load(prepare.resolve_model_path(p.model_path))
    return prepare.build(p, model, lambda name, default, _: flat.get(name, default))


def policy(setting: GraphSetting) -> Callable[[np.ndarray], int]:
    """Return the policy the policy node runs with ``setting.policy``."""
    values = {s.name: setting.policy.get(s.name, s.default) for s in POLICY_PARAMETERS}
    return make_policy(str(values['world']), str(values['policy']), str(values['layout']),
                       str(values['model_path']), int(values['seed']))


@dataclass
class TwinRun:
    """What one twin run's topics carried (the bridge's reports without ``seq``/``stamp``).

    Attributes:
        episodes: the ``episodes`` reports, in order.
        perturbations: the ``perturbations`` reports.
        events: the supervisor's ``supervisor_events`` bodies.
        states: every published state (``record_steps``), in order.
        cmds: every command value the bridge received (``record_steps``), in order.

    """

    episodes: list[dict[str, Any]] = field(default_factory=list)
    perturbations: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    states: list[list[float]] = field(default_factory=list)
    cmds: list[int] = field(default_factory=list)
    #: per episode: the supervisor's nudges, kept nominals (minimal intervention) and stops
    counts: list[dict[str, int]] = field(default_factory=list)


class _Msg:
    """A message as the adapters read it: its ``data`` field."""

    __slots__ = ('data',)

    def __init__(self, data: Any) -> None:
        self.data = data


def run(setting: GraphSetting, episodes: int | None = None, *, record_steps: bool = False,
        model: SafetyModel | None = None, prepared: Supervision | None = None) -> TwinRun:
    """Play ``episodes`` (default: the bridge's ``max_episodes``) of the graph in process.

    ``model``: the supervisor's model instead of loading ``model_path`` (it is prepared, not
    copied: pass a fresh one when the supervisor learns). ``prepared``: the supervision of
    ``setting`` built once (:func:`supervision`) for many runs; each run gets a fresh arbiter.

    Raises:
        ConfigError: for parameters that do not fit, or no episode count.

    """
    params = bridge_params(dict(setting.bridge))
    count = params.max_episodes if episodes is None else episodes
    if count < 1:
        raise ConfigError('give episodes or the bridge a max_episodes >= 1')
    sup = prepared if prepared is not None else supervision(setting, model)
    arbiter = sup.new_arbiter(active=True)
    act = policy(setting)
    stop = STOP[params.world]
    out = TwinRun()
    client = direct_client()
    world = None
    try:
        world, regions = make_world(params, client)
        session = make_session(params, world, regions)
        tick = session.start()
        now = 0
        counts = dict.fromkeys(('nudges', 'kept', 'stops'), 0)
        while True:
            data = [float(v) for v in tick.state]
            if record_steps:
                out.states.append(data)
            now += 1_000_000
            command = _answer(sup, arbiter, act, stop, data, now)
            for event in command.events:
                out.events.append(event.to_dict())
            _count(counts, command)
            value = int(sup.command_value(command))
            if record_steps:
                out.cmds.append(value)
            tick = session.command(value)
            if tick.perturbation is not None:
                out.perturbations.append(tick.perturbation)
            if tick.episode_result is not None:
                out.episodes.append(tick.episode_result)
                out.counts.append(counts)
                counts = dict.fromkeys(counts, 0)
                if session.episodes_done >= count:
                    return out
    finally:
        if world is not None:
            world.close()
        client.disconnect()


def _count(counts: dict[str, int], command: Any) -> None:
    """Count a control step's nudge, kept nominal (minimal intervention) or stop."""
    if command.kind is Kind.ACTION:
        counts['nudges'] += 1
    elif command.kind is Kind.STOP:
        counts['stops'] += 1
    elif command.decision is not None and command.decision.mode is Mode.NOMINAL:
        counts['kept'] += 1


def _answer(sup: Supervision, arbiter: Any, act: Callable[[np.ndarray], int], stop: int,
            data: list[float], now: int) -> Any:
    """The supervisor's command for one state: the node's callbacks, state then nominal."""
    state, error = None, ''
    try:
        state = sup.state_adapter.convert(_Msg(data))
    except _BAD_INPUT as exc:
        error = str(exc)
    first = arbiter.on_state(now, state, error=error)
    # The policy node: a malformed state or a failing policy gets the stop command.
    values = np.asarray(data, dtype=np.float64)
    try:
        nominal = int(act(values)) if np.all(np.isfinite(values)) else stop
    except SelfStabError:
        nominal = stop
    action, payload, error = None, None, ''
    try:
        action, payload = sup.read_nominal(_Msg(nominal))
    except _BAD_INPUT as exc:
        error = str(exc)
    second = arbiter.on_nominal(now, action, error=error, payload=payload)
    # A rejected state is answered at once (the bridge steps on it and drops the second).
    command = first if first is not None else second
    if command is None:
        raise RuntimeError('a lock-step control step without a command')
    return command
