"""Declaring the parameter specs on an rclpy node: descriptors, overrides, runtime changes.

:func:`declare_all` declares a node's :class:`~selfstab_ros.paramspec.ParamSpec` list with
descriptors (description, range, read-only; rclpy then enforces types, ranges and read-only
itself) and checks the overrides against the choices and ranges, raising one
:class:`ConfigError` line naming the parameter and the value. :func:`validator` makes the
``add_on_set_parameters_callback`` that refuses a runtime change the same way;
:func:`qos_profile` turns a topic's QoS parameters into an rclpy profile.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.paramspec import ParamSpec, QosParams, check_all

__all__ = ['declare_all', 'descriptor', 'qos_profile', 'validator']


def descriptor(spec: ParamSpec) -> Any:
    """Return the rcl_interfaces ParameterDescriptor of a spec (type, text, range, read-only)."""
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        ParameterType,
    )
    d = ParameterDescriptor(name=spec.name, description=spec.description,
                            read_only=spec.read_only)
    kind = spec.type
    d.type = {'bool': ParameterType.PARAMETER_BOOL,
              'integer': ParameterType.PARAMETER_INTEGER,
              'double': ParameterType.PARAMETER_DOUBLE,
              'string': ParameterType.PARAMETER_STRING,
              'string_array': ParameterType.PARAMETER_STRING_ARRAY,
              'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY}[kind]
    ranged = spec.low is not None and spec.high is not None
    if kind == 'integer' and ranged:
        d.integer_range = [IntegerRange(from_value=int(spec.low or 0),
                                        to_value=int(spec.high or 0), step=1)]
    elif kind == 'double' and ranged:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low or 0.0),
                                                     to_value=float(spec.high or 0.0),
                                                     step=0.0)]
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return d


def _declare_one(node: Any, spec: ParamSpec) -> Any:
    from rclpy.parameter import Parameter
    if not spec.array_type:
        return node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
    ptype = (Parameter.Type.STRING_ARRAY if spec.array_type == 'string'
             else Parameter.Type.DOUBLE_ARRAY)
    value = node.declare_parameter(spec.name, ptype, descriptor(spec)).value
    if value is None:
        # An empty list has no ROS type of its own: declare typed, then give it the typed [].
        node.set_parameters([Parameter(spec.name, ptype, list(spec.default))])
        value = list(spec.default)
    return value


def declare_all(node: Any, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; return ``{name: value}`` with the overrides applied.

    Raises:
        ConfigError: an override is not one of its choices or out of range: one line naming
            the parameter and the value (``main`` prefixes the node's name); rclpy itself
            raises ``ParameterException`` subclasses for a wrong type or a value outside a
            descriptor range.

    """
    values = {spec.name: _declare_one(node, spec) for spec in specs}
    for spec in specs:
        reason = spec.check(values[spec.name])
        if reason:
            raise ConfigError(reason)
    return values


def validator(specs: Sequence[ParamSpec] | Mapping[str, ParamSpec],
              extra: Callable[[dict[str, Any]], str] | None = None) -> Callable[[list[Any]], Any]:
    """Return an ``add_on_set_parameters_callback`` that refuses changes the specs reject.

    ``extra(changes)`` may add a check across parameters (return the reason, '' when fine).
    """
    by_name = specs if isinstance(specs, Mapping) else {s.name: s for s in specs}

    def on_set(params: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult
        try:
            reason = check_all(by_name, ((p.name, p.value) for p in params))
            if not reason and extra is not None:
                reason = extra({p.name: p.value for p in params})
        except Exception as exc:  # noqa: BLE001 -- refuse what cannot be checked
            reason = f'cannot check the parameters: {exc!r}'
        return SetParametersResult(successful=not reason, reason=reason)
    return on_set


def qos_profile(q: QosParams) -> Any:
    """Return the rclpy ``QoSProfile`` of one topic's parameters (keep last ``depth``)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliability = (ReliabilityPolicy.RELIABLE if q.reliability == 'reliable'
                   else ReliabilityPolicy.BEST_EFFORT)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if q.durability == 'transient_local'
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=q.depth, reliability=reliability,
                      durability=durability)

