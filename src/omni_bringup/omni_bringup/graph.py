"""
The omni-vision graph, described once, as plain data.

Every way of starting the graph reads this table: the launch file
(``launch/omni_graph.launch.py``), ``bag_eval`` (live and offline) and the closed loop of
``omni_lab``. A node's parameters are the whole-graph parameter file (``config/graph.yaml`` of
this package unless another is given), then the calibration file when one is given, then any
per-node overrides; later entries win, as in launch_ros. No rclpy here.

One feedback edge closes the perception loop: the detector and both trackers subscribe to the
localizer's poses (``agv/pose``: relative, as every topic, so ``/agv1/agv/pose`` for a graph in
``/agv1``), to its per-frame status (``agv/pose_status``, with the frame's pose in it: a frame
to predict waits for the previous frame's) and to the base driver's ``odom`` when it runs, and
predict both beacons' pixels from them (omni_tracker.motion_prediction). FEEDBACK lists these
edges; the offline graph (omni_bringup.offline_graph) hands its poses and statuses back the same
way before the next frame.
"""
import os
from dataclasses import dataclass

PACKAGE = 'omni_bringup'
GRAPH_PARAMS = os.path.join('config', 'graph.yaml')

# Optional parts of the graph: the launch argument (and keyword of graph_nodes) adding them.
WITH_RECTIFIER = 'with_rectifier'
WITH_BASE_DRIVER = 'with_base_driver'
WITH_NAVIGATION = 'with_navigation'
WITH_CAMERA = 'with_camera'
WITH_DEBUG_VIEW = 'with_debug_view'
OPTIONS = (WITH_CAMERA, WITH_RECTIFIER, WITH_BASE_DRIVER, WITH_NAVIGATION, WITH_DEBUG_VIEW)
# Launch argument: the nodes with a component run in one process (the perception_graph
# executable of this package) instead of a process each.
SINGLE_PROCESS = 'single_process'
PERCEPTION_EXECUTABLE = 'perception_graph'


class GraphParamsError(ValueError):
    """A whole-graph parameter file that cannot be read; the message says which and why."""


@dataclass(frozen=True)
class GraphNode:
    """One node of the graph: what to run, under which name, with which parameters."""

    package: str
    executable: str
    name: str
    option: str = ''              # '' = always; else one of OPTIONS
    takes_calibration: bool = True  # gets calibration_file when a calibration is given
    remappings: tuple = ()        # (from, to) topic pairs
    # 'module:Class' of the node, for the nodes the single-process perception graph
    # (perception_graph) runs in one process; '' = always a process of its own
    component: str = ''


NODES = (
    # the images: a V4L2 camera on the robot (a bag or the simulator otherwise)
    GraphNode('omni_calib', 'camera', 'camera', option=WITH_CAMERA),
    GraphNode('omni_tracker', 'beacon_detector', 'beacon_detector',
              component='omni_tracker.detector_node:BeaconDetectorNode'),
    GraphNode('omni_tracker', 'beacon_tracker', 'beacon_tracker_a',
              component='omni_tracker.tracker_node:BeaconTrackerNode'),
    GraphNode('omni_tracker', 'beacon_tracker', 'beacon_tracker_b',
              component='omni_tracker.tracker_node:BeaconTrackerNode'),
    GraphNode('omni_localizer', 'localizer', 'localizer',
              component='omni_localizer.localizer_node:LocalizerNode'),
    # after the pose's nodes: in the single process a frame goes to the nodes in this order
    GraphNode('omni_calib', 'rectifier', 'rectifier', option=WITH_RECTIFIER,
              component='omni_calib.rectifier_node:Rectifier'),
    GraphNode('agv_base_driver', 'base_driver', 'base_driver', option=WITH_BASE_DRIVER,
              takes_calibration=False),
    # the closed loop: beacon poses fused with odometry, and the path follower on the fused pose
    GraphNode('omni_navigation', 'pose_fusion', 'pose_fusion', option=WITH_NAVIGATION,
              takes_calibration=False),
    GraphNode('omni_navigation', 'navigator', 'navigator', option=WITH_NAVIGATION,
              takes_calibration=False),
    # pictures and markers of what the graph sees (omni/image_debug, agv/markers)
    GraphNode('omni_tracker', 'debug_view', 'debug_view', option=WITH_DEBUG_VIEW,
              takes_calibration=False),
)


# (publisher node, topic relative to the graph's namespace, subscriber nodes): the feedback edges
FEEDBACK = (
    ('localizer', 'agv/pose', ('beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b')),
    ('localizer', 'agv/pose_status', ('beacon_detector', 'beacon_tracker_a',
                                      'beacon_tracker_b')),
    ('base_driver', 'odom', ('beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b')),
)


def graph_nodes(**options):
    """Return the nodes that always run plus those of every option given true, in order."""
    unknown = sorted(set(options) - set(OPTIONS))
    if unknown:
        raise ValueError('unknown graph option(s) %s (known: %s)'
                         % (', '.join(unknown), ', '.join(OPTIONS)))
    return [node for node in NODES if not node.option or options.get(node.option)]


def perception_nodes(**options):
    """Return the nodes of graph_nodes(**options) the single-process perception graph runs."""
    return [node for node in graph_nodes(**options) if node.component]


def graph_node(name):
    """Return the node of the graph called ``name``."""
    for node in NODES:
        if node.name == name:
            return node
    raise KeyError('no node %r in the graph' % name)


def node_parameters(node, params_file, calibration=None, overrides=None):
    """
    Return the node's launch_ros-style parameter list: files (paths) and dicts, later ones win.

    ``calibration`` None leaves calibration_file to the parameter file; anything else (also a
    launch substitution) is passed to every node that reads the camera model.
    """
    entries = [params_file] if params_file is not None else []
    if calibration is not None and node.takes_calibration:
        entries.append({'calibration_file': calibration})
    if overrides:
        entries.append(dict(overrides))
    return entries


def share_directory():
    """Find this package's installed share folder (over AMENT_PREFIX_PATH), else its source."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = os.path.join(prefix, 'share', PACKAGE)
        if prefix and os.path.isfile(os.path.join(candidate, GRAPH_PARAMS)):
            return candidate
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def default_params_file():
    """Return the whole-graph parameter file the launch file uses by default."""
    return os.path.join(share_directory(), GRAPH_PARAMS)


def load_params_file(path):
    """
    Read a ROS 2 parameter file -> {node name: {param: value}}; '/**' is stored as '**'.

    A section for ``/**/name`` (the node called ``name`` in any namespace, as the workspace's
    files address nodes so that ``__ns`` moves a robot) is stored as ``name``, merged with one
    for ``name`` or ``/name`` in the file's order.
    """
    from omni_common.safe_files import load_yaml_file, SafeFileError
    try:
        data = load_yaml_file(path)       # a regular file, bounded size and nesting
    except SafeFileError as exc:
        raise GraphParamsError('parameter file %s' % exc) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise GraphParamsError('parameter file %s must map node names to ros__parameters' % path)
    nodes = {}
    for name, section in data.items():
        if not isinstance(section, dict) \
                or not isinstance(section.get('ros__parameters', {}), dict):
            raise GraphParamsError("parameter file %s: entry '%s' needs a ros__parameters "
                                   'mapping' % (path, name))
        nodes.setdefault(section_node(name), {}).update(section.get('ros__parameters') or {})
    return nodes


def section_node(key):
    """Return the node name a parameter file's section addresses ('/**/name', '/name': 'name')."""
    name = str(key).lstrip('/')
    return name[len('**/'):] if name.startswith('**/') else name


def resolved_parameters(node, entries):
    """
    Return the values a node gets from node_parameters' list ('**' of each file, then its section).

    What rclpy would set from the same list, without ROS: the offline path builds its cores
    from these so that it runs with the live graph's parameters.
    """
    values = {}
    for entry in entries:
        if isinstance(entry, dict):
            values.update(entry)
            continue
        sections = load_params_file(entry)
        values.update(sections.get('**', {}))
        values.update(sections.get(node.name, {}))
    return values
