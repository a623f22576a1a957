<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>omni_bringup</name>
  <version>0.1.0</version>
  <description>Graph-wide launch and parameters, MCAP bag replay and record tools for the omni-vision AGV graph.</description>
  <maintainer email="robotics@example.com">Omni-vision AGV team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>omni_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>omni_calib</exec_depend>
  <exec_depend>omni_tracker</exec_depend>
  <exec_depend>omni_localizer</exec_depend>
  <exec_depend>agv_base_driver</exec_depend>
  <!-- started by the launch file with with_navigation:=true (omni_bringup.graph) -->
  <exec_depend>omni_navigation</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>omni_testing</test_depend>
  <test_depend>std_msgs</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>nav_msgs</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
