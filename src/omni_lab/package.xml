<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>omni_lab</name>
  <version>0.1.0</version>
  <description>The lab above the product: bag evaluation, demo, tracker comparison, closed loop.</description>
  <maintainer email="robotics@example.com">Omni-vision AGV team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>omni_common</exec_depend>
  <exec_depend>omni_calib</exec_depend>
  <exec_depend>omni_tracker</exec_depend>
  <exec_depend>omni_localizer</exec_depend>
  <exec_depend>omni_navigation</exec_depend>
  <exec_depend>agv_base_driver</exec_depend>
  <exec_depend>omni_bringup</exec_depend>
  <exec_depend>omni_sim</exec_depend>
  <exec_depend>omni_testing</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
