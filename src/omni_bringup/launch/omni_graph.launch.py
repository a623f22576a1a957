"""
The whole localization graph on a robot: ros2 launch omni_bringup omni_graph.launch.py.

Arguments: params_file (whole-graph parameters, default config/graph.yaml of this package),
calibration (camera calibration YAML for rectifier, detector and localizer), with_rectifier,
with_base_driver, with_navigation (pose_fusion and navigator). The nodes, their parameters and
remappings come from omni_bringup.graph, the one description of the graph that bag_eval and the
closed loop start too. Needs a normal ROS 2 Jazzy install (launch is not available in the
pip-only development environment; there the tools start the same nodes as processes).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from omni_bringup import graph

OPTION_HELP = {
    graph.WITH_RECTIFIER: 'also run the rectifier',
    graph.WITH_BASE_DRIVER: 'also run the base driver (serial link to the motor controller)',
    graph.WITH_NAVIGATION: 'also run pose_fusion and the navigator',
}


def generate_launch_description():
    """Declare the arguments and one Node action per node of omni_bringup.graph."""
    share = get_package_share_directory(graph.PACKAGE)
    params = LaunchConfiguration('params_file')
    calibration = LaunchConfiguration('calibration')
    actions = [
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, graph.GRAPH_PARAMS),
                              description='whole-graph parameter file'),
        DeclareLaunchArgument('calibration', default_value='',
                              description='camera calibration YAML (empty: the nominal lens)'),
    ]
    actions += [DeclareLaunchArgument(option, default_value='false',
                                      description=OPTION_HELP[option])
                for option in graph.OPTIONS]
    for node in graph.NODES:
        condition = IfCondition(LaunchConfiguration(node.option)) if node.option else None
        actions.append(Node(package=node.package, executable=node.executable, name=node.name,
                            parameters=graph.node_parameters(node, params, calibration),
                            remappings=list(node.remappings), condition=condition))
    return LaunchDescription(actions)
