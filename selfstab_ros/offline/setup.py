"""What the supervisor of a log ran: its parameters, its model and its topics, for offline use.

The what-if and learning from logs build the node's own supervision
(:func:`selfstab_ros.supervisor.prepare.build`) from, in this order:

1. the parameters: the params files given (read as rcl reads them, later files win), else the
   supervisor config recorded in the log (its ``~/config``, :mod:`selfstab_ros.supervisor.
   config`), else the node's defaults; with both a params file and a recorded config, every
   parameter on which they differ is reported; then the ``-p NAME:=VALUE`` overrides, typed as
   rcl types them;
2. the model: the one given, else ``model_path``; a content digest that differs from the
   model the recorded config names is a warning naming both;
3. the topics: the ones given (:func:`~selfstab_ros.offline.feed.match_topic`), else the
   resolved topics the recorded config names, else the node's relative names.

With neither a params file nor a recorded config, the node's defaults apply except where the
log itself tells: the state and command types of the recorded topics, and the trigger (``paired``
when a nominal is recorded, else ``state`` with the nominal taken as given). :class:`Setup`
says which of these was used. Pure: no rclpy.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.offline.feed import match_topic
from selfstab_ros.paramsfile import overrides_of, read_params
from selfstab_ros.recording.bag import Log
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare
from selfstab_ros.supervisor.adapters import COMMAND_TYPES, STATE_TYPES
from selfstab_ros.supervisor.config import SupervisorConfig
from selfstab_ros.supervisor.prepare import Supervision

#: the roles a log's topics play, and the node's relative name of each
ROLES = {'state': 'state', 'nominal': 'nominal_cmd', 'cmd': 'cmd',
         'events': 'supervisor_events', 'episodes': 'episodes'}
#: a role's key in the config document's ``topics``
_CONFIG_TOPIC = {'state': 'state', 'nominal': 'nominal_cmd', 'cmd': 'cmd',
                 'events': 'supervisor_events'}
_STRING = 'std_msgs/msg/String'


@dataclass(frozen=True)
class Sources:
    """Where the offline tool is told to take what the supervisor ran from.

    Attributes:
        params_files: the node's ``--params-file`` files (none: the recorded config).
        overrides: ``-p NAME:=VALUE`` items applied last.
        node_name: the node whose params file sections apply, and whose recorded config is
            used when the log holds several (its name, or its full name ``/r0/supervisor``).
        model: the model (a file, or a loaded one; None: ``model_path``).
        topics: role -> the recorded topic to read (see ``ROLES``); unnamed roles as above.

    """

    params_files: tuple[str, ...] = ()
    overrides: tuple[str, ...] = ()
    node_name: str = 'supervisor'
    model: str | os.PathLike[str] | SafetyModel | None = None
    topics: Mapping[str, str] = field(default_factory=dict)


@dataclass
class Setup:
    """What the supervisor ran, resolved for one log (see the module docstring).

    Attributes:
        supervision: the node's supervision built from it.
        values: the flat parameter values given (file, config, overrides; defaults left out).
        parameters_from: where the parameters came from, in words.
        config: the recorded config used (or compared with), the first of its node's.
        changes: later config documents of that node, ``(arrival time ns, config)``.
        model_from: the model, in words.
        topics: role -> recorded topic (roles not recorded are absent).
        warnings: mismatches and guesses, one line each.
        overridden: the parameters set by ``-p`` (recorded changes leave them as set).

    """

    supervision: Supervision
    values: dict[str, Any]
    parameters_from: str
    config: SupervisorConfig | None
    changes: list[tuple[int, SupervisorConfig]]
    model_from: str
    topics: dict[str, str]
    warnings: list[str] = field(default_factory=list)
    overridden: frozenset[str] = frozenset()


def recorded_configs(log: Log) -> dict[str, list[tuple[int, SupervisorConfig]]]:
    """Return every supervisor config document in the log, by node, in arrival order.

    A config topic is a ``std_msgs/String`` topic named ``.../config`` holding such documents;
    other strings on such topics are ignored.
    """
    topics = [t for t, c in log.topics.items() if c.type == _STRING and t.endswith('/config')]
    out: dict[str, list[tuple[int, SupervisorConfig]]] = {}
    if not topics:
        return out
    decoders = {t: log.decoder(t) for t in topics}
    for m in log.messages(topics):
        decode = decoders[m.topic]
        if decode is None:
            continue
        try:
            config = SupervisorConfig.from_json(decode(m.data).data)
        except (ConfigError, AttributeError, TypeError, ValueError):
            continue
        time = m.publish_time if m.publish_time > 0 else m.log_time
        out.setdefault(config.node or m.topic[:-len('/config')], []).append((time, config))
    return out


def _node_matches(node: str, name: str) -> bool:
    return node == name or node.rstrip('/').split('/')[-1] == name.strip('/')


def choose_config(configs: Mapping[str, list[tuple[int, SupervisorConfig]]], node_name: str,
                  state_topic: str | None) -> list[tuple[int, SupervisorConfig]]:
    """Return the config documents of the log's supervisor named ``node_name`` (none: [])."""
    mine = {n: docs for n, docs in configs.items() if _node_matches(n, node_name)}
    if len(mine) > 1 and state_topic:
        by_state = {n: d for n, d in mine.items() if d[0][1].topics.get('state') == state_topic}
        mine = by_state or mine
    if len(mine) > 1:
        raise ConfigError(f'the log holds the config of several supervisors ('
                          f'{", ".join(sorted(mine))}): choose one with --node-name or '
                          '--state-topic')
    return next(iter(mine.values()), [])


def _params_files(paths: Sequence[str], node_name: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for path in paths:
        flat.update(read_params(path, node_name, supervisor_params.kinds()))
    return flat


def _effective(values: Mapping[str, Any], actions: Sequence[str]) -> dict[str, Any]:
    """Every parameter's value as the node takes it (defaults, the resolved commands)."""
    params = supervisor_params.params_from_values(dict(values), 'parameters')
    out = {name: getattr(params, name) for name in supervisor_params.SPECS
           if hasattr(params, name)}
    out.update({f'qos.{t}': q for t, q in params.qos.items()})
    out.update({f'plan.{k}': v for k, v in vars(params.plan).items()})
    commands = supervisor_params.resolve_commands(
        lambda name, default, _: values.get(name, default), actions, params.cmd_type)
    out.update({f'commands.{k}': tuple(v) if hasattr(v, 'tolist') else v
                for k, v in commands.items()})
    return out


def _differences(given: Mapping[str, Any], ran: Mapping[str, Any], actions: Sequence[str],
                 limit: int = 8) -> list[str]:
    """The parameters on which two sources' effective values differ."""
    try:
        a, b = _effective(given, actions), _effective(ran, actions)
    except SelfStabError as exc:
        return [f'cannot compare: {exc}']
    out = [f'{name} {a.get(name)!r} (ran {b.get(name)!r})'
           for name in sorted({*a, *b}) if a.get(name) != b.get(name)]
    if len(out) > limit:
        out = out[:limit] + [f'{len(out) - limit} more']
    return out


def _type_name(log: Log, topic: str | None) -> str | None:
    return log.topics[topic].type if topic is not None and topic in log.topics else None


def _inferred(log: Log, topics: Mapping[str, str]) -> tuple[dict[str, Any], list[str]]:
    """The parameters a log tells by itself: the message types and the trigger."""
    out: dict[str, Any] = {}
    said = []
    state = _type_name(log, topics.get('state'))
    by_message = {v.message: k for k, v in STATE_TYPES.items()}
    if state in by_message and by_message[state] != 'float64_multi_array':
        out['state_type'] = by_message[state]
    by_command = {v: k for k, v in COMMAND_TYPES.items()}
    for role, name in (('nominal', 'nominal_type'), ('cmd', 'cmd_type')):
        kind = by_command.get(_type_name(log, topics.get(role)) or '')
        if kind is not None:
            out[name] = kind
    if 'cmd_type' not in out and 'nominal_type' in out:
        out['cmd_type'] = out['nominal_type']
    out['trigger'] = 'paired' if 'nominal' in topics else 'state'
    said.append(', '.join(f'{k} {v}' for k, v in out.items()))
    return out, said


def _topics(log: Log, wanted: Mapping[str, str], config: SupervisorConfig | None,
            warnings: list[str]) -> dict[str, str]:
    recorded = sorted(log.topics)
    out: dict[str, str] = {}
    for role, relative in ROLES.items():
        if role in wanted:
            found = match_topic(recorded, wanted[role])
            if found is None:
                if role == 'state':
                    raise ConfigError(f'state topic {wanted[role]!r} is not in {log.path} '
                                      f'(recorded: {", ".join(recorded) or "none"}); set '
                                      '--state-topic')
                raise ConfigError(f'{role} topic {wanted[role]!r} is not in {log.path} '
                                  f'(recorded: {", ".join(recorded) or "none"})')
            out[role] = found
            continue
        named = config.topics.get(_CONFIG_TOPIC.get(role, '')) if config is not None else None
        if named and named in log.topics:
            out[role] = named
            continue
        found = match_topic(recorded, relative)
        if found is not None:
            out[role] = found
        elif role == 'state':
            raise ConfigError(f'no state topic {named or relative!r} in {log.path} (recorded: '
                              f'{", ".join(recorded) or "none"}); set --state-topic')
        elif role == 'nominal':
            warnings.append(f"no nominal topic {named or relative!r} recorded: the policy's "
                            'command is taken as given (set --nominal-topic)')
    return out


def resolve_setup(log: Log, sources: Sources) -> Setup:
    """Return what the log's supervisor ran, as ``sources`` say to take it.

    Raises:
        ConfigError: a bad params file or override, a missing state topic, parameters that do
            not fit the model, several recorded supervisors and none chosen; ModelFormatError:
            a bad model file.

    """
    warnings: list[str] = []
    all_configs = recorded_configs(log)
    state_hint = (match_topic(sorted(log.topics), sources.topics['state'])
                  if 'state' in sources.topics else None)
    docs = choose_config(all_configs, sources.node_name, state_hint)
    config = docs[0][1] if docs else None
    topics = _topics(log, sources.topics, config, warnings)
    if log.decoder(topics['state']) is None:
        raise ConfigError(f'state topic {topics["state"]} cannot be decoded: '
                          + '; '.join(log.report.warnings[-1:]))
    if sources.params_files:
        values = _params_files(sources.params_files, sources.node_name)
        where = 'the params file' + ('s ' if len(sources.params_files) > 1 else ' ') + \
            ', '.join(sources.params_files)
    elif config is not None:
        values = {k: v for k, v in config.parameters.items() if v is not None}
        where = f'the supervisor config recorded in the log ({config.node}, {config.why})'
    else:
        values, said = _inferred(log, topics)
        where = ("the node's defaults (no params file, no supervisor config in the log), "
                 f'with what the log tells: {said[0]}')
    overridden = overrides_of(sources.overrides, supervisor_params.kinds(),
                                 sources.node_name)
    if overridden:
        values.update(overridden)
        where += ', then ' + ' '.join(f'-p {o}' for o in sources.overrides)
    try:
        params = supervisor_params.params_from_values(values, 'parameters')
    except ConfigError as exc:
        raise ConfigError(f'{where}: {exc}') from None
    model, model_from = _model(sources.model, params.model_path, config, warnings)
    if sources.params_files and config is not None:
        ran = {k: v for k, v in config.parameters.items() if v is not None}
        given = _params_files(sources.params_files, sources.node_name)
        diff = _differences(given, ran, tuple(model.actions))
        if diff:
            warnings.append(f'the params file differs from what {config.node} ran (its '
                            f'config in the log): {"; ".join(diff)}')
    try:
        supervision = prepare.build(params, model,
                                    lambda name, default, _: values.get(name, default))
    except SelfStabError as exc:
        raise ConfigError(f'the parameters do not fit the model: {exc}') from None
    return Setup(supervision, values, where, config, docs[1:], model_from, topics, warnings,
                 frozenset(overridden))


def _model(given: str | os.PathLike[str] | SafetyModel | None, model_path: str,
           config: SupervisorConfig | None, warnings: list[str]) -> tuple[SafetyModel, str]:
    if isinstance(given, SafetyModel):
        return given, 'the model given'
    path = str(given) if given is not None else ''
    if not path:
        if not model_path:
            raise ConfigError('no model: give one (--model) or a model_path parameter')
        path = prepare.resolve_model_path(model_path)
        if config is not None and not os.path.isfile(path):
            raise ConfigError(f'{config.node} ran the model {model_path}, which is not here '
                              f'({path}); give it with --model')
    model = SafetyModel.load(path)
    if config is not None:
        problem = config.model_check(path)
        if problem:
            warnings.append(problem)
    return model, path


__all__ = ['ROLES', 'Setup', 'Sources', 'choose_config', 'recorded_configs', 'resolve_setup']
