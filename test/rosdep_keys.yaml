# The dependency keys package.xml files may use besides workspace packages
# (test/test_package_dependencies.py checks every <*depend> against this file).
#
# ros_packages: ROS 2 Jazzy packages, resolved by rosdep from the distribution itself; the
# Python ones are importable from this environment's ros-jazzy-* wheels (the test checks that).
ros_packages:
  - ament_flake8
  - ament_index_python
  - ament_pep257
  - builtin_interfaces
  - diagnostic_msgs
  - geometry_msgs
  - launch
  - launch_ros
  - nav_msgs
  - rcl_interfaces
  - rclpy
  - rosgraph_msgs
  - sensor_msgs
  - std_msgs
  - std_srvs
  - visualization_msgs

# rosdep_keys: system and pip keys. Each was verified in ros/rosdistro rosdep/python.yaml as
# stored by the reference index (commit 000730dc5f916eb05b15d3f183bd1c17bf1b4722), except where
# the line says otherwise.
rosdep_keys:
  - python3-hypothesis          # python.yaml: debian/ubuntu python3-hypothesis
  - python3-matplotlib          # python.yaml: debian/ubuntu python3-matplotlib
  - python3-numpy               # python.yaml: debian/ubuntu python3-numpy
  - python3-opencv              # python.yaml: debian/ubuntu python3-opencv
  - python3-pytest              # python.yaml: debian/ubuntu python3-pytest
  - python3-pytest-benchmark    # python.yaml: debian/ubuntu python3-pytest-benchmark
  - python3-scipy               # python.yaml: debian/ubuntu python3-scipy
  - python3-serial              # python.yaml: debian/ubuntu python3-serial
  - python3-sklearn             # python.yaml: debian/ubuntu python3-sklearn
  - python3-tqdm                # python.yaml: debian/ubuntu python3-tqdm
  - python3-yaml                # python.yaml: debian/ubuntu python3-yaml
  # No system package: pip keys. Not in the stored python.yaml copy (older than these keys);
  # verified by the merged rosdistro pull requests that added them.
  - python3-rosbags-pip         # ros/rosdistro#37795 "Add python3-rosbags-pip" (merged 2023-06)
  - python3-mcap-pip            # ros/rosdistro#46833 adds/uses python3-mcap-pip (merged 2025-07)
# zstandard is not listed: nothing imports it; mcap's pip package requires it (and lz4), so
# python3-mcap-pip brings it. python3-zstandard, python3-rosbags and python3-mcap are not keys.
