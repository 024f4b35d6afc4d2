"""The one ``main`` every node executable shares: init, spin, shut down cleanly.

Ctrl-C and an external shutdown end quietly; a bad parameter (a ``SelfStabError`` or rclpy's
``ParameterException`` raised while the node is built) prints one line naming it and exits 2;
the node is destroyed and rclpy shut down whatever happened.
"""
from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException

from selfstab_ros.core.errors import SelfStabError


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
