"""selfstab_ros: runtime safety supervision of learned robot policies by self-stabilization.

Everything that decides is pure (no ROS, no PyBullet): :mod:`selfstab_ros.core` (regions,
Omega, Psi, the stabilizer, model files), :mod:`selfstab_ros.worlds` (grid and lander dynamics)
and :mod:`selfstab_ros.supervisor.arbiter` (the decision -> command rule). The rclpy nodes (the
supervisor's lifecycle node :mod:`selfstab_ros.ros.supervisor_node`, the MCAP recorder) decide
nothing but are not thin: they convert messages, run the lifecycle, parameters, diagnostics and
services, and keep a hostile graph from killing or latching them.
"""

__version__ = '0.2.0'
