"""
The whole localization graph on a robot: ros2 launch omni_bringup omni_graph.launch.py.

Arguments: namespace (the robot's, e.g. agv1: every node and topic under /agv1, so robots share a
DDS domain; default none), params_file (whole-graph parameters, default config/graph.yaml of this
package; its sections address nodes as /**/<name>, so they apply in any namespace),
calibration (camera calibration YAML for camera, rectifier, detector and localizer), with_camera
(the V4L2 camera node), with_rectifier, with_base_driver, with_navigation (pose_fusion and
navigator), with_debug_view (the debug pictures and markers), single_process (the perception
nodes -- detector, trackers, localizer and the rectifier if asked -- in one perception_graph
process sharing each frame, instead of a process each). The nodes, their parameters and
remappings come from omni_bringup.graph, the one description of the graph that bag_eval and the
closed loop start too. Needs a normal ROS 2 Jazzy install (launch is not available in the
pip-only development environment; there the tools start the same nodes as processes).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import AndSubstitution, LaunchConfiguration, NotSubstitution
from launch_ros.actions import Node
from omni_bringup import graph

OPTION_HELP = {
    graph.WITH_CAMERA: 'also run the camera node (V4L2; its source, size and rate in the params '
                       'file)',
    graph.WITH_RECTIFIER: 'also run the rectifier',
    graph.WITH_BASE_DRIVER: 'also run the base driver (serial link to the motor controller)',
    graph.WITH_NAVIGATION: 'also run pose_fusion and the navigator',
    graph.WITH_DEBUG_VIEW: 'also draw omni/image_debug and agv/markers (debug_view)',
}


def generate_launch_description():
    """Declare the arguments and one Node action per node of omni_bringup.graph."""
    share = get_package_share_directory(graph.PACKAGE)
    params = LaunchConfiguration('params_file')
    calibration = LaunchConfiguration('calibration')
    namespace = LaunchConfiguration('namespace')
    actions = [
        DeclareLaunchArgument('namespace', default_value='',
                              description="the robot's namespace (empty: the root namespace)"),
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, graph.GRAPH_PARAMS),
                              description='whole-graph parameter file'),
        DeclareLaunchArgument('calibration', default_value='',
                              description='camera calibration YAML (empty: the nominal lens)'),
    ]
    actions += [DeclareLaunchArgument(option, default_value='false',
                                      description=OPTION_HELP[option])
                for option in graph.OPTIONS]
    actions.append(DeclareLaunchArgument(
        graph.SINGLE_PROCESS, default_value='false',
        description='run the perception nodes in one process (%s)' % graph.PERCEPTION_EXECUTABLE))
    single = LaunchConfiguration(graph.SINGLE_PROCESS)
    for node in graph.NODES:
        condition = IfCondition(LaunchConfiguration(node.option)) if node.option else None
        if node.component:    # in the single process instead, when single_process is true
            condition = UnlessCondition(single) if not node.option else IfCondition(
                AndSubstitution(LaunchConfiguration(node.option), NotSubstitution(single)))
        actions.append(Node(package=node.package, executable=node.executable, name=node.name,
                            parameters=graph.node_parameters(node, params, calibration),
                            namespace=namespace, remappings=list(node.remappings),
                            condition=condition))
    # No name= here: launch_ros would rename every node of the process. The parameter file's
    # sections address the nodes by their graph names; the calibration goes to all ('/**').
    actions.append(Node(package=graph.PACKAGE, executable=graph.PERCEPTION_EXECUTABLE,
                        arguments=['--with-rectifier',
                                   LaunchConfiguration(graph.WITH_RECTIFIER)],
                        parameters=[params, {'calibration_file': calibration}],
                        namespace=namespace, condition=IfCondition(single)))
    return LaunchDescription(actions)
