"""Running nodes: the one ``main`` every node executable shares, and the executors they spin on.

:func:`run_node` reads the command line first (``--help`` prints the usage and the parameter
table and exits 0 before rclpy starts; a bad ``-p`` rule or params file is one line and exit 2,
:mod:`selfstab_ros.ros.node_command`), then inits rclpy, builds the node, spins and shuts down
cleanly: Ctrl-C and an external shutdown end quietly; a bad parameter (a ``SelfStabError`` or
rclpy's ``ParameterException`` raised while the node is built) prints one line naming it and
exits 2; the node is destroyed and rclpy shut down whatever happened. :func:`make_executor` and
:func:`spin` are the executor the ``executor`` parameter names and the loop that spins it.
"""
from __future__ import annotations

import faulthandler
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.task import Future

from selfstab_ros.commandline import silence_closed_stdout
from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.paramsfile import ParamsFileError, check_command_line, parse_overrides
from selfstab_ros.ros.node_command import Executable, check, help_text, wants_help

__all__ = ['Executable', 'is_events_executor', 'make_executor', 'run_node', 'spin']


def make_executor(kind: str, context: Any = None) -> Any:
    """Return the executor named by the ``executor`` parameter."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(executor: Any, context: Any, node: Any = None) -> None:
    """Spin until the context shuts down (SIGINT/SIGTERM, or rclpy.shutdown).

    Returns, or raises ``ExternalShutdownException`` as ``rclpy.spin`` does when the shutdown
    comes during a call of the executor (:func:`run_node` ends quietly on both).

    The EventsExecutor spins in ``spin_until_future_complete`` on a future that never
    completes, 0.1 s at a time: every ready callback and timer runs inside one call instead of
    returning to Python after each (``spin_once``), which costs a fleet process about a seventh
    of its CPU per state (docs/fleet.md, the executor). Its ``spin()`` is never used: in this
    rclpy it neither fires timers nor returns on SIGINT. Other executors spin ``spin_once`` in
    a loop. An exception out of a callback is logged (throttled) and answered with the stop
    command on ``node``, and spinning goes on.
    """
    events = is_events_executor(executor)
    never = Future() if events else None
    while context.ok():
        try:
            if never is not None:
                executor.spin_until_future_complete(never, timeout_sec=0.1)
            else:
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as exc:  # noqa: BLE001 -- nothing on the graph may kill the node
            if never is not None:  # the interrupted call left its done callback on the future
                never = Future()
            if node is None or not context.ok():
                raise
            try:
                node.report_error('spin', exc)
                node.publish_stop()
            except Exception:  # noqa: BLE001, S110 -- the context is going down
                pass


def shut_down(executor: Any, nodes: Any) -> None:
    """Take ``nodes`` off ``executor`` and shut it down (the end of a node process's spin).

    Called in a ``finally`` after :func:`spin`, before :func:`run_node` destroys the nodes and
    shuts rclpy down, so the executor is not left to the garbage collector to destroy after
    them, during interpreter exit.
    """
    for node in nodes:
        try:
            executor.remove_node(node)
        except Exception:  # noqa: BLE001, S110 -- the context is going down
            pass
    executor.shutdown(timeout_sec=1.0)


def is_events_executor(executor: Any) -> bool:
    """Whether ``executor`` is rclpy's EventsExecutor (a C++ type, no ``Executor`` subclass)."""
    return type(executor).__name__ == 'EventsExecutor'


def run_node(name: str, make_node: Callable[[], Any], args: list[str] | None = None,
             spin: Callable[[Any], None] | None = None,
             executable: Executable | None = None) -> None:
    """Build the node with ``make_node`` and spin it (``rclpy.spin`` unless ``spin`` is given).

    ``executable``: the parameters the process declares, for ``--help`` and the ``-p`` check
    (without it ``--help`` shows no table and only the rules' YAML is checked). Ends quietly
    on Ctrl-C, an external shutdown, and an exception that the shutdown caused (the context
    already down: out of a callback, or out of the node's construction when the Ctrl-C came
    while it started); exits 2 with one line for a bad argument, parameter or params file.
    """
    argv = list(sys.argv if args is None else args)
    try:  # a crash in a C extension prints where it happened, on stderr
        faulthandler.enable()
    except (OSError, ValueError, AttributeError):  # io.UnsupportedOperation: no real stderr
        pass
    if wants_help(argv):
        try:
            print(help_text(executable or Executable(name, '', ())), flush=True)
        except BrokenPipeError:  # --help | head: a closed stdout ends quietly
            silence_closed_stdout()
        raise SystemExit(0)
    # One line naming the file and key, or the rule, where rcl would print a traceback or
    # (a rule of another type than the file's value) silently keep the file's value.
    kinds = executable.kinds() if executable else None
    problem = check_command_line(argv, name, kinds) or (
        check(argv, executable) if executable else _rules_only(argv))
    if problem:
        print(f'{name}: {problem}', file=sys.stderr)
        raise SystemExit(2)
    try:
        rclpy.init(args=args)
    except RuntimeError as exc:  # rcl's RCLError: arguments it cannot parse, one line
        unknown = type(exc).__name__ == 'UnknownROSArgsError'  # its text is the list alone
        print(f'{name}: ' + ('unknown ROS arguments: ' if unknown else '')
              + ' '.join(str(exc).split()), file=sys.stderr)
        raise SystemExit(2) from None
    node = None
    try:
        node = make_node()
        (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (SelfStabError, ParameterException) as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        raise SystemExit(2) from None
    except Exception:
        # rclpy shuts the context down on SIGINT/SIGTERM from its own signal thread; a callback
        # or a node's construction running then fails on the closed context (a publish or a
        # subscription raises RCLError). That is the shutdown the user asked for, not an
        # error: end quietly, as on KeyboardInterrupt. (rclpy.init above: the default context.)
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def _rules_only(argv: list[str]) -> str:
    """'' or why the ``-p`` rules do not parse (the check of an executable without specs)."""
    try:
        parse_overrides(argv[1:])
    except ParamsFileError as exc:
        return str(exc)
    return ''
