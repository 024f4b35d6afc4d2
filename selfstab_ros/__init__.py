"""selfstab_ros: runtime safety supervision of learned robot policies by self-stabilization.

The pure core (no ROS, no PyBullet) is :mod:`selfstab_ros.core`; the rclpy node shells live in
``selfstab_ros/*_node.py``.
"""

__version__ = '0.1.0'
