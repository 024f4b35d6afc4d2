"""Test configuration: keep DDS on loopback and give each test run its own ROS domain."""
import os

# Set before any test imports rclpy: discovery stays on this machine, and concurrent test runs
# (CI, a developer, a second checkout) never see each other's nodes.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
if 'SELFSTAB_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['SELFSTAB_TEST_DOMAIN_ID']
else:
    os.environ['ROS_DOMAIN_ID'] = str(10 + os.getpid() % 90)
os.environ.setdefault('MPLBACKEND', 'Agg')
