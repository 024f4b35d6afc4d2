"""The example's simulated base: Odometry out, Twist in, shoves; real rclpy on one executor."""
import json

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from selfstab_ros.testing import RosHarness
from sim_bridge.holonomic_node import HolonomicBridgeNode


def test_timed_base_stops_on_silence_and_reports_shoves():
    ros = RosHarness()
    try:
        base = ros.add(HolonomicBridgeNode(context=ros.context, parameter_overrides=[
            Parameter('lockstep', value=False), Parameter('rate_hz', value=50.0),
            Parameter('wait_for_subscribers', value=0), Parameter('start_delay', value=0.0),
            Parameter('cmd_timeout', value=0.2), Parameter('seed', value=4)]))
        probe = ros.add(Node('probe', context=ros.context))
        odom, shoves = [], []
        probe.create_subscription(Odometry, 'odom', odom.append, 10)
        probe.create_subscription(String, 'perturbations',
                                  lambda m: shoves.append(json.loads(m.data)), 10)
        cmd = probe.create_publisher(Twist, 'cmd_vel', 10)
        ros.spin_until(lambda: len(odom) >= 5, what='odometry')
        assert odom[-1].header.frame_id == 'odom' and odom[-1].child_frame_id == 'base_link'
        start_x = odom[-1].pose.pose.position.x
        east = Twist()
        east.linear.x = 0.5
        ros.spin_until(lambda: (cmd.publish(east) or True)
                       and odom[-1].pose.pose.position.x > start_x + 0.05, what='driving east')
        assert odom[-1].twist.twist.linear.x > 0.1
        # commands go silent: after cmd_timeout the base commands zero velocity itself
        ros.spin_until(lambda: abs(odom[-1].twist.twist.linear.x) < 1e-3, what='stopping')
        client = probe.create_client(Trigger, 'holonomic_base/shove')
        future = client.call_async(Trigger.Request())
        ros.spin_until(lambda: future.done() and shoves, what='a shove')
        speed = sum(v * v for v in shoves[0]['delta_v']) ** 0.5
        assert shoves[0]['seq'] == 0 and 1.0 <= speed <= 2.0 and base.shoves == 1
    finally:
        ros.close()
