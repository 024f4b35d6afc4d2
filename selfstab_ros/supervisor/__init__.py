"""The supervisor: a pure arbiter (the decision rule) and the rclpy lifecycle node around it.

The node decides nothing (the arbiter does) but is not thin: it converts messages
(``adapters``), declares and validates parameters (``params``), runs the lifecycle, diagnostics
and services, and answers every hostile request without an exception out of spin.

Importing this package loads no rclpy: ``node`` is imported only by who runs the node.
"""
