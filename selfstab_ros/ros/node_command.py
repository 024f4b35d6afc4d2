"""The command line of a node executable, read before rclpy starts: ``--help`` and ``-p`` rules.

``ros2 run selfstab_ros supervisor --help`` prints the usage and the node's parameter table and
exits 0, before rclpy is initialised (no DDS participant). A ``-p name:=value`` rule is checked
against the node's :class:`~selfstab_ros.ros.params.ParamSpec` list as rcl would type it
(:func:`selfstab_ros.paramsfile.parse_overrides`): an unknown name or a value of the wrong type
is one line and exit 2, like a bad params file. Without this check rcl ignores a rule whose
type differs from the params file's value, and rclpy ignores a name no node declares, so a
mistyped override would leave the node running on other values. Pure: no rclpy.
"""
from __future__ import annotations

import difflib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from fnmatch import fnmatch

from selfstab_ros.helptext import plain
from selfstab_ros.paramsfile import ParamsFileError, parse_overrides
from selfstab_ros.paramspec import ParamSpec, table

#: Parameters rclpy declares on every node itself.
BUILTIN: tuple[ParamSpec, ...] = (
    ParamSpec('use_sim_time', False, 'take the time from /clock (rclpy declares it)'),
    ParamSpec('start_type_description_service', True, 'offer ~/get_type_description '
              '(rclpy declares it)', True),
)

__all__ = ['BUILTIN', 'Executable', 'check', 'help_text', 'non_ros_arguments', 'wants_help']


@dataclass(frozen=True)
class Executable:
    """What one node executable declares, for ``--help`` and for checking ``-p`` rules.

    ``name``: the executable and node name; ``summary``: its description (a docstring);
    ``parameters``: every node's specs; ``patterns``: (glob, kind) of names declared from
    other parameters' values (the supervisor's ``commands.*``), kind '' for any;
    ``nodes``: further node names in the process (the fleet's ``supervisor``s), for rules
    written ``node:name:=value``.
    """

    name: str
    summary: str
    parameters: tuple[ParamSpec, ...]
    patterns: tuple[tuple[str, str], ...] = ()
    nodes: tuple[str, ...] = ()

    def specs(self) -> dict[str, ParamSpec]:
        """Every parameter by name, rclpy's own included."""
        return {s.name: s for s in (*self.parameters, *BUILTIN)}

    def kinds(self) -> Mapping[str, str]:
        """Parameter name -> ROS type, patterns included: what ``-p`` values must be."""
        return _Kinds(self)

    def kind_of(self, name: str) -> str | None:
        """The ROS type of ``name``; '' for a pattern of any type, None for an unknown name."""
        spec = self.specs().get(name)
        if spec is not None:
            return spec.type
        return next((kind for pattern, kind in self.patterns if fnmatch(name, pattern)), None)


class _Kinds(Mapping[str, str]):
    """An executable's parameter kinds as a mapping that also answers for its patterns."""

    def __init__(self, executable: Executable) -> None:
        self._executable = executable
        self._names = {name: spec.type for name, spec in executable.specs().items()}

    def __getitem__(self, name: str) -> str:
        kind = self._executable.kind_of(name)
        if kind is None:
            raise KeyError(name)
        return kind

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def non_ros_arguments(argv: Sequence[str]) -> list[str]:
    """Return the arguments outside ``--ros-args ... [--]``, the program name (first) left out."""
    out: list[str] = []
    inside = False
    for arg in list(argv)[1:]:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif not inside:
            out.append(arg)
    return out


def wants_help(argv: Sequence[str]) -> bool:
    """Whether ``-h`` or ``--help`` is among the non-ROS arguments."""
    return any(a in ('-h', '--help') for a in non_ros_arguments(argv))


def help_text(executable: Executable) -> str:
    """Return what ``--help`` prints: usage, the description and the parameter table."""
    usage = (f'usage: ros2 run selfstab_ros {executable.name} [--help] '
             '[--ros-args [--params-file FILE] [-p NAME:=VALUE]... [-r FROM:=TO]...]')
    lines = [usage, '', plain(executable.summary, paragraphs=1), '',
             'Parameters (set with -p NAME:=VALUE or a --params-file; values are typed as in '
             'YAML: 3 an integer, 3.0 a double, yes/no a boolean, quoted text a string):', '',
             table(executable.parameters).rstrip('\n')]
    if executable.patterns:
        lines += ['', 'Also declared from other parameters: '
                  + ', '.join(f'{p} ({kind or "integer or double"})'
                              for p, kind in executable.patterns) + '.']
    lines += ['', 'rclpy declares use_sim_time on every node too. Exit codes: 0 after Ctrl-C '
              'or an external shutdown, 2 for a bad argument, parameter or params file.']
    return '\n'.join(lines)


def _node_names(argv: Sequence[str], executable: Executable) -> set[str]:
    names = {executable.name, *executable.nodes}
    args = list(argv)
    for i, arg in enumerate(args[:-1]):
        rule = args[i + 1]
        if arg in ('-r', '--remap') and rule.rpartition(':=')[0].endswith('__node'):
            names.add(rule.rpartition(':=')[2])
    return names


def check(argv: Sequence[str], executable: Executable) -> str:
    """Return '' or one line saying what is wrong with the command line (see module).

    Arguments outside ``--ros-args`` other than ``--help``, a ``-p`` rule rcl cannot parse,
    an unknown parameter name and a value of the wrong type are refused; a rule naming
    another node (``other:name:=value``) is that node's business.
    """
    extra = non_ros_arguments(argv)
    if extra:
        return (f'unrecognized arguments: {" ".join(extra)} (ROS arguments follow '
                '--ros-args; --help lists the parameters)')
    try:
        rules = parse_overrides(list(argv)[1:], executable.kinds())
    except ParamsFileError as exc:
        return str(exc)
    mine = _node_names(argv, executable)
    for key in rules:
        node, _, name = key.rpartition(':')
        if node and node not in mine:
            continue
        if executable.kind_of(name) is None:
            close = difflib.get_close_matches(name, list(executable.specs()), n=1)
            hint = f'; did you mean {close[0]}?' if close else '; --help lists them'
            return f'-p {name}: {executable.name} has no parameter {name}{hint}'
    return ''
