"""The ROS shell's shared pieces: running nodes and executors, one parameter spec (``params``).

Everything here may import rclpy; nothing under ``selfstab_ros.core``, ``selfstab_ros.worlds`` or
the arbiter imports this package (test/selfstab_ros/test_import_direction.py). The resource
lookup is pure and used by the worlds too, so it is ``selfstab_ros.resources``, not here.
"""
