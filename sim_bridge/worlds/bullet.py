"""The one way we open PyBullet: a headless ``BulletClient`` handle that callers pass around."""
from __future__ import annotations

from typing import Any


def direct_client() -> Any:
    """Return a new headless (``pybullet.DIRECT``) physics client handle.

    Every world takes such a handle; nothing here connects a module-global client, so several
    worlds (tests, benchmark, bridge) live side by side in one process.
    """
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    return BulletClient(connection_mode=pybullet.DIRECT)
