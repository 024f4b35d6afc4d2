"""Checking a ROS 2 ``--params-file`` before rcl reads it, and reading it without ROS.

rcl's YAML parser types every unquoted scalar on its own: ``y``, ``n``, ``yes``, ``no``, ``on``,
``off``, ``true``, ``false`` (in three cases) are booleans, digits are integers, and a list must
hold one type. So ``actions: [N, S, E, W]`` is a list of a boolean and strings, which rcl refuses
with a traceback; ``rate_hz: 10`` is an integer where the supervisor declares a double.
:func:`check_params_file` applies the same rules (through PyYAML's node tree, which keeps
whether a scalar was quoted) and returns one line naming the file and the key, and
:func:`read_params` returns the parameters of one node as a flat ``{dotted name: value}``
mapping typed as rcl would type them. Pure: no rclpy.
"""
from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from selfstab_ros.core.errors import ConfigError

#: rcl_yaml_param_parser's boolean words (unquoted)
TRUE_WORDS = frozenset(('Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'))
FALSE_WORDS = frozenset(('N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off',
                         'OFF'))
_INT = re.compile(r'^[-+]?(0|[1-9][0-9]*|0[xX][0-9a-fA-F]+|0[0-7]+)$')
_FLOAT_WORDS = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan, '.inf': math.inf,
                '.Inf': math.inf, '.INF': math.inf, '-.inf': -math.inf, '-.Inf': -math.inf,
                '-.INF': -math.inf, '+.inf': math.inf}
PARAMETERS_KEY = 'ros__parameters'


class ParamsFileError(ConfigError):
    """A params file is unreadable, not YAML, or holds a value ROS would reject or mistype."""


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    return 'string'


def scalar(text: str, plain: bool) -> Any:
    """Return a YAML scalar typed as rcl types it (quoted scalars are always strings)."""
    if not plain:
        return text
    if text in TRUE_WORDS:
        return True
    if text in FALSE_WORDS:
        return False
    if _INT.match(text):
        return int(text, 0) if not re.match(r'^[-+]?0[0-7]+$', text) else int(text, 8)
    if text in _FLOAT_WORDS:
        return _FLOAT_WORDS[text]
    if '_' in text:  # Python's float() reads 1_000, rcl's strtod does not
        return text
    try:
        return float(text)
    except ValueError:
        return text


def _article(kind: str) -> str:
    return ('an ' if kind[0] in 'aeiou' else 'a ') + kind


def _hint(text: str, value: Any) -> str:
    return (f"unquoted {text} is read by ROS as the boolean {str(value).lower()} (rcl reads "
            "y/n/yes/no/on/off/true/false as booleans); quote it: '" + text + "'")


def _compose(path: Path) -> Any:
    import yaml

    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsFileError(f'{path}: cannot read the params file: {exc}') from None
    try:
        return yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ParamsFileError(f'{path}: {where}not valid YAML: {problem}') from None


def _convert(node: Any, key: str, source: Path, out: dict[str, Any],
             expected: Mapping[str, str]) -> None:
    import yaml

    line = f' (line {node.start_mark.line + 1})'
    if isinstance(node, yaml.MappingNode):
        for k_node, v_node in node.value:
            name = str(k_node.value)
            _convert(v_node, f'{key}.{name}' if key else name, source, out, expected)
        return
    if isinstance(node, yaml.SequenceNode):
        values = []
        for i, item in enumerate(node.value):
            if not isinstance(item, yaml.ScalarNode):
                raise ParamsFileError(f'{source}: {key}[{i}]{line}: a list of lists or '
                                      'mappings is not a ROS parameter')
            values.append(scalar(item.value, item.style is None))
        kinds = {_kind(v) for v in values}
        want = expected.get(key, '')
        if len(kinds) > 1 or (want == 'string_array' and kinds - {'string'}):
            bad = next((i for i, v in enumerate(values) if isinstance(v, bool)), None)
            if bad is not None and ('string' in kinds or want == 'string_array'):
                raise ParamsFileError(f'{source}: {key}[{bad}]{line}: '
                                      + _hint(node.value[bad].value, values[bad]))
            if kinds == {'integer', 'double'} or want == 'double_array':
                raise ParamsFileError(f'{source}: {key}{line}: a list of doubles needs a '
                                      f'decimal point in every number, got {values}')
            raise ParamsFileError(f'{source}: {key}{line}: a list must hold one type, this '
                                  f'one mixes {", ".join(sorted(kinds))}: {values}')
        if want == 'double_array' and kinds == {'integer'}:
            raise ParamsFileError(f'{source}: {key}{line}: a list of doubles needs a decimal '
                                  f'point in every number, got {values}')
        out[key] = values
        return
    value = scalar(node.value, node.style is None)
    want = expected.get(key, '') or (_command_kind(key) if expected else '')
    got = _kind(value)
    if want and want != got and not want.endswith('_array'):
        if want == 'string' and got == 'bool':
            raise ParamsFileError(f'{source}: {key}{line}: ' + _hint(node.value, value))
        if want == 'double' and got == 'integer':
            raise ParamsFileError(f'{source}: {key}{line}: {node.value} is an integer; the '
                                  f'parameter is a double: write {node.value}.0')
        shown = node.value if got != 'string' else repr(node.value)
        raise ParamsFileError(f'{source}: {key}{line}: {shown} is {_article(got)}; the '
                              f'parameter is {_article(want)}')
    out[key] = value


def _command_kind(key: str) -> str:
    """The kind of a supervisor ``commands.*`` parameter: twist components are doubles."""
    parts = key.split('.')
    if parts[0] != 'commands' or len(parts) < 2:
        return ''
    if len(parts) == 2:
        return ''  # int32 command values: an integer; rclpy reports other types itself
    return 'double' if parts[-2] in ('linear', 'angular') else ''


def _matches(section: str, node_name: str) -> bool:
    if section in ('/**', '**'):
        return True
    last = section.rstrip('/').split('/')[-1]
    return last == node_name


def read_params(path: str | os.PathLike[str], node_name: str | None = None,
                expected: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Check a params file and return one node's parameters as ``{dotted name: value}``.

    ``node_name``: merge the ``/**`` section and every section naming that node (its last path
    element), in file order; None: every section. ``expected``: parameter kinds (``bool``,
    ``integer``, ``double``, ``string``, ``string_array``, ``double_array``) to check values
    against, as rclpy would on declaring them.

    Raises:
        ParamsFileError: with one line naming the file, the key and (where known) the line.

    """
    import yaml

    source = Path(path)
    root = _compose(source)
    if root is None:
        raise ParamsFileError(f'{source}: the params file is empty')
    if not isinstance(root, yaml.MappingNode):
        raise ParamsFileError(f'{source}: a params file is a mapping of node names to '
                              f'{PARAMETERS_KEY}, got a {root.tag.rsplit(":", 1)[-1]}')
    params: dict[str, Any] = {}
    for k_node, v_node in root.value:
        section = str(k_node.value)
        line = f' (line {k_node.start_mark.line + 1})'
        if not isinstance(v_node, yaml.MappingNode):
            raise ParamsFileError(f'{source}: {section}{line}: must be a mapping holding '
                                  f'{PARAMETERS_KEY}')
        body = {str(k.value): v for k, v in v_node.value}
        if PARAMETERS_KEY not in body:
            raise ParamsFileError(f'{source}: {section}{line}: has no {PARAMETERS_KEY} key '
                                  f'(found: {", ".join(body) or "nothing"})')
        inner = body[PARAMETERS_KEY]
        if not isinstance(inner, yaml.MappingNode):
            raise ParamsFileError(f'{source}: {section}.{PARAMETERS_KEY}: must be a mapping of '
                                  'parameter names to values')
        values: dict[str, Any] = {}
        mine = node_name is None or _matches(section, node_name)
        # Every section must parse as rcl parses it; only this node's are typed by its schema.
        _convert(inner, '', source, values, (expected or {}) if mine else {})
        if mine:
            params.update(values)
    return params


def supervisor_kinds() -> dict[str, str]:
    """Return the supervisor's parameter kinds from its schema (for ``expected``)."""
    from selfstab_ros.supervisor import params as schema
    return schema.kinds()


#: names a supervisor takes beyond its schema: the per-action command values, rclpy's own
_COMMAND_NAME = re.compile(r'^commands\.[^.\s]+(\.(linear|angular)\.[xyz])?$')
_RCLPY_PARAMETERS = {'use_sim_time': 'bool'}


def parse_override(text: str, expected: Mapping[str, str] | None = None,
                   node_name: str | None = None) -> tuple[str, Any]:
    """Return ``(name, value)`` of one ``-p NAME:=VALUE``, typed as rcl types it.

    The value is read as a YAML value with the params file's rules (:func:`scalar`: ``10`` an
    integer, ``10.0`` a double, unquoted ``N`` the boolean false, ``[a, b]`` a string array);
    ``NODE:NAME:=VALUE`` applies to the node ``node_name`` only (else ``('', None)``).
    ``expected`` (parameter kinds, e.g. :func:`supervisor_kinds`) refuses an unknown name
    (``commands.*`` and ``use_sim_time`` are always known) and a value of another type, as
    rclpy refuses it when the node declares the parameter.

    Raises:
        ParamsFileError: one line naming the parameter: no ``:=``, a value that is no ROS
            parameter value, an unknown name, a wrong type.

    """
    import yaml

    name, sep, value = text.partition(':=')
    shown = f'-p {text}'
    if not sep or not name.strip():
        raise ParamsFileError(f'{shown}: expected NAME:=VALUE')
    name = name.strip()
    if ':' in name:
        node, _, name = name.rpartition(':')
        if node_name is not None and node.rstrip('/').split('/')[-1] != node_name:
            return '', None
    try:
        root = yaml.compose(value, Loader=yaml.SafeLoader) if value.strip() else None
    except yaml.YAMLError as exc:
        raise ParamsFileError(f'{shown}: not a ROS parameter value: '
                              f'{getattr(exc, "problem", None) or exc}') from None
    if root is None:
        raise ParamsFileError(f'{shown}: no value (write {name}:="" for an empty string)')
    if isinstance(root, yaml.SequenceNode) and not root.value:
        raise ParamsFileError(f'{shown}: an empty list has no type that rcl can tell; leave '
                              'the parameter out for its default')
    if expected is not None and name not in expected and name not in _RCLPY_PARAMETERS \
            and not _COMMAND_NAME.match(name):
        raise ParamsFileError(f'{shown}: unknown parameter {name!r}')
    kinds = {**_RCLPY_PARAMETERS, **(expected or {})}
    out: dict[str, Any] = {}
    try:
        _convert(root, name, Path('-p'), out, kinds if expected is not None else {})
    except ParamsFileError as exc:  # '-p: name (line 1): ...' -> '-p name:=value: ...'
        reason = str(exc).split(': ', 2)[-1]
        raise ParamsFileError(f'{shown}: {reason}') from None
    if name not in out:
        raise ParamsFileError(f'{shown}: a mapping is not a ROS parameter value')
    return name, out[name]


def parse_overrides(items: Sequence[str], expected: Mapping[str, str] | None = None,
                    node_name: str | None = None) -> dict[str, Any]:
    """Return ``{name: value}`` of ``-p`` overrides in order (a later one wins); see above."""
    out: dict[str, Any] = {}
    for item in items:
        name, value = parse_override(item, expected, node_name)
        if name:
            out[name] = value
    return out


def params_files(argv: Sequence[str]) -> list[str]:
    """Return the ``--params-file`` arguments of a ROS command line."""
    args = list(argv)
    return [args[i + 1] for i, a in enumerate(args[:-1]) if a == '--params-file']


def check_command_line(argv: Sequence[str], node_name: str) -> str:
    """Return '' or one line saying what is wrong with a params file on the command line.

    The supervisor's values are also checked against its parameter kinds.
    """
    expected = supervisor_kinds() if node_name == 'supervisor' else None
    for path in params_files(argv):
        try:
            read_params(path, node_name, expected)
        except ParamsFileError as exc:
            return str(exc)
    return ''
