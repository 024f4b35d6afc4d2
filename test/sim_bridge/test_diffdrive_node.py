"""The diff-drive example's base and driver: Odometry with a quaternion, Twist in, shoves."""
import json
import math

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from selfstab_ros.supervisor.adapters import yaw_from_quaternion
from selfstab_ros.testing import RosHarness
from sim_bridge.diffdrive_node import DiffDriveBaseNode, WaypointDriverNode, yaw_to_quaternion


def test_the_quaternion_carries_the_heading_the_supervisor_reads():
    for yaw in (0.0, 1.0, -2.5, math.pi - 1e-6):
        assert abs(yaw_from_quaternion(*yaw_to_quaternion(yaw)) - yaw) < 1e-9


def test_timed_base_turns_brakes_on_silence_and_lands_shoves():
    ros = RosHarness()
    try:
        base = ros.add(DiffDriveBaseNode(context=ros.context, parameter_overrides=[
            Parameter('lockstep', value=False), Parameter('rate_hz', value=50.0),
            Parameter('dt', value=0.02), Parameter('wait_for_subscribers', value=0),
            Parameter('start_delay', value=0.0), Parameter('cmd_timeout', value=0.2),
            Parameter('seed', value=4)]))
        probe = ros.add(Node('probe', context=ros.context))
        odom, shoves = [], []
        probe.create_subscription(Odometry, 'odom', odom.append, 10)
        probe.create_subscription(String, 'perturbations',
                                  lambda m: shoves.append(json.loads(m.data)), 10)
        cmd = probe.create_publisher(Twist, 'cmd_vel', 10)
        ros.spin_until(lambda: len(odom) >= 5, what='odometry')
        assert odom[-1].header.frame_id == 'odom' and odom[-1].child_frame_id == 'base_link'
        q = odom[-1].pose.pose.orientation
        start = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        left = Twist()
        left.angular.z = 1.0

        def turned():
            cmd.publish(left)
            q = odom[-1].pose.pose.orientation
            return abs(math.remainder(yaw_from_quaternion(q.x, q.y, q.z, q.w) - start,
                                      2 * math.pi)) > 0.3
        ros.spin_until(turned, what='turning left')
        assert odom[-1].twist.twist.angular.z > 0.3
        assert odom[-1].twist.twist.angular.z <= 1.0 + 1e-9  # bounded by the command
        # commands go silent: after cmd_timeout the base brakes to rest by itself
        ros.spin_until(lambda: abs(odom[-1].twist.twist.angular.z) < 1e-9, what='braking')
        client = probe.create_client(Trigger, 'diffdrive_base/shove')
        future = client.call_async(Trigger.Request())
        ros.spin_until(lambda: future.done() and shoves, what='a shove')
        landing = shoves[0]['landing']
        assert shoves[0]['seq'] == 0 and base.shoves == 1
        assert 1.2 <= max(abs(landing[0]), abs(landing[1])) <= 2.4
    finally:
        ros.close()


def test_the_driver_drives_towards_waypoints_with_the_example_twists():
    ros = RosHarness()
    try:
        ros.add(WaypointDriverNode(context=ros.context, parameter_overrides=[
            Parameter('seed', value=2)]))
        probe = ros.add(Node('probe', context=ros.context))
        sent = []
        probe.create_subscription(Twist, 'cmd_vel', sent.append, 10)
        pub = probe.create_publisher(Odometry, 'odom', 10)
        ros.spin_until(lambda: pub.get_subscription_count() > 0, what='the driver')
        msg = Odometry()
        msg.pose.pose.orientation.w = 1.0
        ros.spin_until(lambda: (pub.publish(msg) or True) and len(sent) >= 3, what='commands')
        twists = {(t.linear.x, t.angular.z) for t in sent}
        assert twists <= {(0.3, 0.0), (-0.3, 0.0), (0.0, 1.0), (0.0, -1.0), (0.0, 0.0)}
    finally:
        ros.close()
