"""
Launch the whole localization graph on a robot (ros2 launch omni_bringup omni_graph.launch.py).

Arguments: params_file (whole-graph parameters, default config/graph.yaml of this package),
calibration (camera calibration YAML for rectifier/tracker/localizer), with_rectifier,
with_base_driver. Needs a normal ROS 2 Jazzy install (launch is not available in the pip-only
development environment; there the tests start the same executables as processes).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory('omni_bringup')
    params = LaunchConfiguration('params_file')
    calibration = LaunchConfiguration('calibration')
    common = [params, {'calibration_file': calibration}]
    return LaunchDescription([
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'graph.yaml'),
                              description='whole-graph parameter file'),
        DeclareLaunchArgument('calibration', default_value='',
                              description='camera calibration YAML (empty: the nominal lens)'),
        DeclareLaunchArgument('with_rectifier', default_value='false'),
        DeclareLaunchArgument('with_base_driver', default_value='false'),
        Node(package='omni_calib', executable='rectifier', name='rectifier', parameters=common,
             condition=IfCondition(LaunchConfiguration('with_rectifier'))),
        Node(package='omni_tracker', executable='beacon_detector', name='beacon_detector',
             parameters=common),
        Node(package='omni_tracker', executable='beacon_tracker', name='beacon_tracker_a',
             parameters=common),
        Node(package='omni_tracker', executable='beacon_tracker', name='beacon_tracker_b',
             parameters=common),
        Node(package='omni_localizer', executable='localizer', name='localizer',
             parameters=common),
        Node(package='agv_base_driver', executable='base_driver', name='base_driver',
             parameters=[params], condition=IfCondition(LaunchConfiguration('with_base_driver'))),
    ])
