"""One parameter spec for every node, pure: typed, described, ranged, read-only, QoS per topic.

A node lists its parameters once as :class:`ParamSpec` values. :func:`check` refuses a value
outside its choices or range (one line naming the parameter); :func:`values_from_flat` reads a
params file's flat values against the specs (offline tools start no node); :func:`table`
prints the spec as the Markdown table the docs carry; :func:`qos_specs` gives the
``qos.<topic>.depth|reliability|durability`` parameters of a node's topics and
:func:`read_qos` their values. Declaring them on an rclpy node is :mod:`selfstab_ros.ros.params`.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from selfstab_ros.core.errors import ConfigError

RELIABILITIES = ('reliable', 'best_effort')
DURABILITIES = ('volatile', 'transient_local')

__all__ = ['DURABILITIES', 'RELIABILITIES', 'ParamSpec', 'QosDefault', 'QosParams', 'check',
           'check_all', 'qos_specs', 'read_qos', 'table', 'values_from_flat']


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (which gives its type), description, constraints.

    ``low``/``high``: an inclusive range (numbers); ``choices``: the allowed strings;
    ``read_only``: set at start only (``dynamic`` is its opposite); ``array_type``: ``'string'``
    or ``'double'`` for list parameters, whose default may be ``[]``.
    """

    name: str
    default: Any
    description: str
    read_only: bool = False
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    array_type: str = ''

    @property
    def type(self) -> str:
        """The ROS parameter type: bool, integer, double, string, string_array, double_array."""
        if self.array_type:
            return f'{self.array_type}_array'
        d = self.default
        if isinstance(d, bool):
            return 'bool'
        if isinstance(d, int):
            return 'integer'
        if isinstance(d, float):
            return 'double'
        if isinstance(d, str):
            return 'string'
        raise ConfigError(f'parameter {self.name}: default {d!r} has no ROS type '
                          '(a list needs array_type)')

    @property
    def dynamic(self) -> bool:
        """Whether the parameter may change while the node runs."""
        return not self.read_only

    def check(self, value: Any) -> str:
        """Return why ``value`` is not acceptable ('' when it is): choices and range."""
        if self.choices and value not in self.choices:
            return f'{self.name} must be one of {list(self.choices)}, got {value!r}'
        if (self.low is not None and self.high is not None and not isinstance(value, bool)
                and isinstance(value, (int, float)) and not self.low <= value <= self.high):
            return f'{self.name} = {value} is out of range [{self.low:g}, {self.high:g}]'
        return ''

    def accepts_type(self, value: Any) -> bool:
        """Whether ``value`` has this parameter's type (an int is a fine double)."""
        kind = self.type
        if kind.endswith('_array'):
            return isinstance(value, (list, tuple))
        if kind == 'bool':
            return isinstance(value, bool)
        if kind == 'integer':
            return isinstance(value, int) and not isinstance(value, bool)
        if kind == 'double':
            return isinstance(value, (int, float)) and not isinstance(value, bool)
        return isinstance(value, str)


def check(specs: Mapping[str, ParamSpec], name: str, value: Any) -> str:
    """Return why ``value`` is not acceptable for ``name`` ('' when it is or is not a spec)."""
    spec = specs.get(name)
    return spec.check(value) if spec is not None else ''


def check_all(specs: Mapping[str, ParamSpec], changes: Iterable[tuple[str, Any]]) -> str:
    """Return the first reason a batch of changes is unacceptable ('' when all are fine)."""
    for name, value in changes:
        reason = check(specs, name, value)
        if reason:
            return reason
    return ''


def values_from_flat(specs: Sequence[ParamSpec], flat: Mapping[str, Any],
                     source: str = 'parameters') -> dict[str, Any]:
    """Return ``{name: value}`` of flat values (a parameter file's), defaults for missing ones.

    Raises:
        ConfigError: a value of the wrong type, out of range or not one of the choices,
            naming ``source`` and the parameter.

    """
    values: dict[str, Any] = {}
    for spec in specs:
        value = flat.get(spec.name, spec.default)
        if not spec.accepts_type(value):
            raise ConfigError(f'{source}: {spec.name} = {value!r} is not of the type of its '
                              f'default {spec.default!r}')
        if spec.type == 'double':
            value = float(value)
        reason = spec.check(value)
        if reason:
            raise ConfigError(f'{source}: {reason}')
        values[spec.name] = value
    return values


def _cell(text: str) -> str:
    return text.replace('|', '\\|').replace('\n', ' ')


def table(specs: Iterable[ParamSpec]) -> str:
    """Return the specs as a Markdown table (name, type, default, constraints, description)."""
    rows = ['| parameter | type | default | constraints | description |',
            '|---|---|---|---|---|']
    for s in specs:
        limits = []
        if s.low is not None and s.high is not None:
            limits.append(f'[{s.low:g}, {s.high:g}]')
        if s.choices:
            limits.append(' / '.join(s.choices))
        if s.read_only:
            limits.append('read-only')
        default = repr(s.default) if isinstance(s.default, str) else str(s.default)
        rows.append(f'| `{s.name}` | {s.type} | `{_cell(default)}` | {_cell(", ".join(limits))} '
                    f'| {_cell(s.description)} |')
    return '\n'.join(rows) + '\n'


# --- QoS per topic -------------------------------------------------------------------------


@dataclass(frozen=True)
class QosDefault:
    """The default QoS of one topic (what the node used before QoS was configurable)."""

    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'


@dataclass(frozen=True)
class QosParams:
    """Reliability, history depth and durability of one topic, as configured."""

    reliability: str
    depth: int
    durability: str = 'volatile'


def qos_specs(topics: Mapping[str, QosDefault], max_depth: int = 100000) -> list[ParamSpec]:
    """Return ``qos.<topic>.reliability|depth|durability`` specs (read-only) for each topic."""
    out = []
    for topic, d in topics.items():
        out += [
            ParamSpec(f'qos.{topic}.reliability', d.reliability,
                      f'QoS reliability of the {topic} topic', True, choices=RELIABILITIES),
            ParamSpec(f'qos.{topic}.depth', d.depth, f'QoS history depth (keep last) of the '
                      f'{topic} topic', True, 1, max_depth),
            ParamSpec(f'qos.{topic}.durability', d.durability,
                      f'QoS durability of the {topic} topic', True, choices=DURABILITIES),
        ]
    return out


def read_qos(values: Mapping[str, Any], topics: Iterable[str]) -> dict[str, QosParams]:
    """Return topic -> :class:`QosParams` from the ``qos.<topic>.*`` values."""
    return {t: QosParams(str(values[f'qos.{t}.reliability']), int(values[f'qos.{t}.depth']),
                         str(values[f'qos.{t}.durability'])) for t in topics}
