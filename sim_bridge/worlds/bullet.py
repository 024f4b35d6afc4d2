"""The one way we open PyBullet: a headless ``BulletClient`` handle that callers pass around."""
from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence C-level stdout and stderr (PyBullet prints its build time and argv[0])."""
    try:
        fds = [sys.stdout.fileno(), sys.stderr.fileno()]
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, 'wb') as null:
            for fd in fds:
                os.dup2(null.fileno(), fd)
        yield
    finally:
        for fd, copy in zip(fds, saved):
            os.dup2(copy, fd)
            os.close(copy)


def direct_client() -> Any:
    """Return a new headless (``pybullet.DIRECT``) physics client handle.

    Every world takes such a handle; nothing here connects a module-global client, so several
    worlds (tests, benchmark, bridge) live side by side in one process.
    """
    with _quiet():
        from selfstab_ros.extras import pybullet

        from pybullet_utils.bullet_client import BulletClient

        return BulletClient(connection_mode=pybullet.DIRECT)
