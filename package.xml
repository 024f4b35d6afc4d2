<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>selfstab_ros</name>
  <version>0.2.0</version>
  <description>
    Runtime safety supervision of learned robot policies by self-stabilization: a supervisor
    node that returns a perturbed robot to its safe region with stabilizing nudges learned in
    training, MCAP recording and replay; a PyBullet sim bridge (grid robot, lander) as an
    optional extra.
  </description>
  <maintainer email="maintainers@selfstab-ros.dev">selfstab_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <!-- The runtime only. The simulator (pybullet, gymnasium), figures and progress bars
       (matplotlib, tqdm), Dask and the experiments are optional extras, installed with pip:
       requirements-<extra>.txt, see selfstab_ros/extras.py. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
