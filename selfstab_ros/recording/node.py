"""An alias of the recorder node, for scripts that run it by this module path.

``python -m selfstab_ros.recording.node ARGS`` is ``python -m selfstab_ros.ros.recorder ARGS``
(``ros2 run selfstab_ros`` runs the same ``main``). The node lives in the ROS layer
(``selfstab_ros.ros``); this module is placed there by the layer table of
``test/selfstab_ros/test_import_direction.py``.
"""
from __future__ import annotations

from selfstab_ros.ros.recorder import main

__all__ = ['main']

if __name__ == '__main__':  # not a command of its own: the node's executable
    main()
