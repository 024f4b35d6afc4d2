"""Running nodes: the one ``main`` every node executable shares, and the executors they spin on.

:func:`run_node` inits rclpy, builds the node, spins and shuts down cleanly: Ctrl-C and an
external shutdown end quietly; a bad parameter (a ``SelfStabError`` or rclpy's
``ParameterException`` raised while the node is built) prints one line naming it and exits 2;
the node is destroyed and rclpy shut down whatever happened. :func:`make_executor` and
:func:`spin` are the executor the ``executor`` parameter names and the loop that spins it.
"""
from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from selfstab_ros.core.errors import SelfStabError

__all__ = ['make_executor', 'run_node', 'spin']


def make_executor(kind: str, context: Any = None) -> Any:
    """Return the executor named by the ``executor`` parameter."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(executor: Any, context: Any, node: Any = None) -> None:
    """Spin until the context shuts down (SIGINT/SIGTERM, or rclpy.shutdown).

    ``spin_once`` in a loop: in this rclpy, ``EventsExecutor.spin()`` neither fires timers
    nor returns on SIGINT, while ``spin_once`` does both. An exception out of a callback is
    logged (throttled) and answered with the stop command on ``node``, and spinning goes on.
    """
    while context.ok():
        try:
            executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as exc:  # noqa: BLE001 -- nothing on the graph may kill the node
            if node is None or not context.ok():
                raise
            try:
                node.report_error('spin', exc)
                node.publish_stop()
            except Exception:  # noqa: BLE001, S110 -- the context is going down
                pass


def run_node(name: str, make_node: Callable[[], Any], args: list[str] | None = None,
             spin: Callable[[Any], None] | None = None) -> None:
    """Build the node with ``make_node`` and spin it (``rclpy.spin`` unless ``spin`` is given)."""
    from selfstab_ros.tools.paramsfile import check_command_line
    problem = check_command_line(sys.argv if args is None else args, name)
    if problem:  # one line naming the file and key, where rcl would print a traceback
        print(f'{name}: {problem}', file=sys.stderr)
        raise SystemExit(2)
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (SelfStabError, ParameterException) as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
