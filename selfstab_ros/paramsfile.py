"""Checking a ROS 2 ``--params-file`` before rcl reads it, and reading it without ROS.

rcl's YAML parser types every unquoted scalar on its own: ``y``, ``n``, ``yes``, ``no``, ``on``,
``off``, ``true``, ``false`` (in three cases) are booleans, digits are integers, and a list must
hold one type. So ``actions: [N, S, E, W]`` is a list of a boolean and strings, which rcl refuses
with a traceback; ``rate_hz: 10`` is an integer where the supervisor declares a double.
:func:`check_params_file` applies the same rules (through PyYAML's node tree, which keeps
whether a scalar was quoted) and returns one line naming the file and the key, and
:func:`read_params` returns the parameters of one node as a flat ``{dotted name: value}``
mapping typed as rcl would type them. :func:`parse_overrides` types the ``-p name:=value``
rules of a command line the same way (rcl parses each value as a YAML scalar or list). Pure: no
rclpy.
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
_HEX_FLOAT = re.compile(r'^[-+]?0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)[pP][-+]?[0-9]+$')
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
    """Return a YAML scalar typed as rcl types it (quoted scalars are always strings).

    rcl tries its boolean words, then an integer (``strtol``: decimal, ``0x`` hex, leading-0
    octal), then a double (``strtod``), else keeps the text.
    """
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
    if _HEX_FLOAT.match(text):  # strtod reads C99 hex floats; Python's float() does not
        return float.fromhex(text)
    if '_' in text:  # Python's float() skips underscores; strtod stops at them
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


def _convert(node: Any, key: str, source: Path | str, out: dict[str, Any],
             expected: Mapping[str, str], lines: bool = True) -> None:
    import yaml

    line = f' (line {node.start_mark.line + 1})'

    def at(index: str = '') -> str:  # where the value is: file, key and line, or the -p rule
        return f'{source}: {key}{index}{line}' if lines else f'{source} {key}{index}'

    if isinstance(node, yaml.MappingNode):
        for k_node, v_node in node.value:
            name = str(k_node.value)
            _convert(v_node, f'{key}.{name}' if key else name, source, out, expected, lines)
        return
    if isinstance(node, yaml.SequenceNode):
        values = []
        for i, item in enumerate(node.value):
            if not isinstance(item, yaml.ScalarNode):
                raise ParamsFileError(f'{at(f"[{i}]")}: a list of lists or '
                                      'mappings is not a ROS parameter')
            values.append(scalar(item.value, item.style is None))
        kinds = {_kind(v) for v in values}
        want = expected.get(key, '')
        if want and not want.endswith('_array'):
            raise ParamsFileError(f'{at()}: a list; the parameter is {_article(want)}')
        if len(kinds) > 1 or (want == 'string_array' and kinds - {'string'}):
            bad = next((i for i, v in enumerate(values) if isinstance(v, bool)), None)
            if bad is not None and ('string' in kinds or want == 'string_array'):
                raise ParamsFileError(f'{at(f"[{bad}]")}: '
                                      + _hint(node.value[bad].value, values[bad]))
            if kinds == {'integer', 'double'} or want == 'double_array':
                raise ParamsFileError(f'{at()}: a list of doubles needs a '
                                      f'decimal point in every number, got {values}')
            raise ParamsFileError(f'{at()}: a list must hold one type, this '
                                  f'one mixes {", ".join(sorted(kinds))}: {values}')
        if want == 'double_array' and kinds == {'integer'}:
            raise ParamsFileError(f'{at()}: a list of doubles needs a decimal '
                                  f'point in every number, got {values}')
        out[key] = values
        return
    value = scalar(node.value, node.style is None)
    want = expected.get(key, '') or (_command_kind(key) if expected else '')
    got = _kind(value)
    if want.endswith('_array'):
        raise ParamsFileError(f'{at()}: {node.value!r} is one value; the parameter is a list '
                              f'({want}): write it in brackets')
    if want and want != got:
        if want == 'string' and got == 'bool':
            raise ParamsFileError(f'{at()}: ' + _hint(node.value, value))
        if want == 'double' and got == 'integer':
            raise ParamsFileError(f'{at()}: {node.value} is an integer; the '
                                  f'parameter is a double: write {node.value}.0')
        shown = node.value if got != 'string' else repr(node.value)
        raise ParamsFileError(f'{at()}: {shown} is {_article(got)}; the '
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


#: names a supervisor takes beyond its schema: the per-action command values, rclpy's own
_COMMAND_NAME = re.compile(r'^commands\.[^.\s]+(\.(linear|angular)\.[xyz])?$')
_RCLPY_PARAMETERS = {'use_sim_time': 'bool'}


def parse_rule(rule: str, expected: Mapping[str, str] | None = None,
               shown: str = '-p') -> tuple[str, str, Any]:
    """Return ``(node, name, value)`` of one ``NAME:=VALUE`` rule, the value typed as rcl does.

    rcl reads the value as YAML with the params file's rules (:func:`scalar`): ``10`` an
    integer, ``10.0`` a double, unquoted ``N`` the boolean false, anything quoted a string,
    ``[a, b]`` a list of one type. ``NODE:NAME:=VALUE`` gives the node (else ``''``).
    ``expected``: parameter kinds to check the value's type against (a name it lacks is
    checked by the caller: see :func:`parse_override`).

    Raises:
        ParamsFileError: one line naming the parameter (``-p NAME: ...``): no ``:=``, no
            value, a mapping or a list of mixed types, a value of another kind.

    """
    import yaml

    name, sep, text = rule.partition(':=')
    if not sep or not name.strip():
        raise ParamsFileError(f'{shown} {rule!r}: a parameter rule is name:=value')
    node, _, name = name.strip().rpartition(':')
    try:
        value_node = yaml.compose(text, Loader=yaml.SafeLoader) if text.strip() else None
    except yaml.YAMLError as exc:
        problem = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
        raise ParamsFileError(f'{shown} {rule}: not a YAML value: {problem}') from None
    if value_node is None or isinstance(value_node, yaml.MappingNode):
        raise ParamsFileError(f'{shown} {rule}: the value must be a scalar or a list '
                              '(quote a string holding ": " or "{"; write "" for an empty one)')
    if isinstance(value_node, yaml.SequenceNode) and not value_node.value:
        raise ParamsFileError(f'{shown} {rule}: an empty list has no type that rcl can tell; '
                              'leave the parameter out for its default')
    values: dict[str, Any] = {}
    kinds: Mapping[str, str] = {}
    if expected is not None:  # rclpy's own parameters are declared on every node
        kinds = _RCLPY_PARAMETERS if name in _RCLPY_PARAMETERS and name not in expected \
            else expected
    _convert(value_node, name, shown, values, kinds, lines=False)
    return node, name, values[name]


def parse_override(text: str, expected: Mapping[str, str] | None = None,
                   node_name: str | None = None) -> tuple[str, Any]:
    """Return ``(name, value)`` of one ``-p NAME:=VALUE`` of an offline tool (:func:`parse_rule`).

    ``NODE:NAME:=VALUE`` applies to the node ``node_name`` only (else ``('', None)``).
    ``expected`` (parameter kinds, e.g. the supervisor's ``params.kinds()``) also refuses an
    unknown name (``commands.*`` and ``use_sim_time`` are always known), as a node refuses it.

    Raises:
        ParamsFileError: one line naming the parameter.

    """
    node, name, value = parse_rule(text, expected)
    if node and node_name is not None and node.rstrip('/').split('/')[-1] != node_name:
        return '', None
    if expected is not None and name not in expected and name not in _RCLPY_PARAMETERS \
            and not _COMMAND_NAME.match(name):
        raise ParamsFileError(f'-p {name}: unknown parameter {name!r}')
    return name, value


def overrides_of(rules: Sequence[str], expected: Mapping[str, str] | None = None,
                 node_name: str | None = None) -> dict[str, Any]:
    """Return ``{name: value}`` of ``-p`` rules in order (a later one wins): see above."""
    out: dict[str, Any] = {}
    for rule in rules:
        name, value = parse_override(rule, expected, node_name)
        if name:
            out[name] = value
    return out


def params_files(argv: Sequence[str]) -> list[str]:
    """Return the ``--params-file`` arguments of a ROS command line."""
    args = list(argv)
    return [args[i + 1] for i, a in enumerate(args[:-1]) if a == '--params-file']


def check_command_line(argv: Sequence[str], node_name: str,
                       expected: Mapping[str, str] | None = None) -> str:
    """Return '' or one line saying what is wrong with a params file on the command line.

    ``expected``: the node's parameter kinds, to check its values' types against.
    """
    for path in params_files(argv):
        try:
            read_params(path, node_name, expected)
        except ParamsFileError as exc:
            return str(exc)
    return ''


def _ros_arguments(argv: Sequence[str]) -> list[str]:
    """Return the ROS arguments of a command line: what follows each ``--ros-args`` up to ``--``.

    A sequence without ``--ros-args`` is taken as ROS arguments as a whole.
    """
    args = list(argv)
    if '--ros-args' not in args:
        return args
    out: list[str] = []
    inside = False
    for arg in args:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif inside:
            out.append(arg)
    return out


def parse_overrides(ros_args: Sequence[str],
                    expected: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Return the ``-p``/``--param`` rules of a command line as ``{name: value}``, typed like rcl.

    ``ros_args``: a whole command line (only what follows ``--ros-args`` counts, up to ``--``)
    or ROS arguments alone; each rule as :func:`parse_rule` reads it. A rule that names a node
    (``supervisor:rate_hz:=5.0``) keeps the node in its key (``'supervisor:rate_hz'``); a later
    rule for the same key replaces an earlier one.

    Raises:
        ParamsFileError: one line naming the rule, for a rule rcl would refuse or a value not
            of the ``expected`` kind.

    """
    args = _ros_arguments(ros_args)
    out: dict[str, Any] = {}
    for i, arg in enumerate(args):
        if arg in ('-p', '--param'):
            node, name, value = parse_rule(args[i + 1] if i + 1 < len(args) else '',
                                           expected, arg)
            out[f'{node}:{name}' if node else name] = value
    return out
