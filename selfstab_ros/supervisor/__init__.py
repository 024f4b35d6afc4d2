"""The supervisor: a pure arbiter (the decision rule) and the thin rclpy node around it.

Importing this package loads no rclpy: ``node`` is imported only by who runs the node.
"""
