"""
The perception graph's cores in one process, without DDS: what the live graph computes.

Built from omni_bringup.graph (the same parameter file, calibration and per-node overrides as
the processes the launch file and bag_eval start), the detector, tracker and localizer cores
run frame by frame in the live graph's order, their outputs passing through the same message
conversions as on the wire, so a bag gives the poses a lockstep live replay gives.
"""
from dataclasses import dataclass

from omni_bringup import graph
from omni_common.params import ParameterError, values_from_parameters
from omni_common.stamps import ns_to_stamp
from omni_localizer.localizer_core import LocalizerCore, PARAMETERS as LOCALIZER_PARAMETERS
from omni_localizer.localizer_messages import (frame_status, pose_message, status_confidence,
                                               status_state, track_measurement,
                                               track_pixel_velocity, TrackError)
from omni_tracker import tracker_core
from omni_tracker.detector_core import PARAMS as DETECTOR_PARAMS
from omni_tracker.pipeline import TrackingGraph

DETECTOR = 'beacon_detector'
LOCALIZER = 'localizer'
TRACKER_EXECUTABLE = 'beacon_tracker'
DECLARATIONS = {DETECTOR: DETECTOR_PARAMS, TRACKER_EXECUTABLE: tracker_core.PARAMS,
                LOCALIZER: LOCALIZER_PARAMETERS}


def node_values(node, params_file, calibration=None, overrides=None):
    """Return a graph node's parameters as declare_parameters gives them in the live node."""
    entries = graph.node_parameters(node, params_file, calibration, overrides)
    return values_from_parameters(DECLARATIONS[node.executable],
                                  graph.resolved_parameters(node, entries))


@dataclass
class GraphValues:
    """The parameter namespaces of the perception nodes."""

    detector: object
    trackers: list
    localizer: object


def graph_values(params_file, calibration=None, overrides=None):
    """
    Return the GraphValues of the graph's detector, trackers and localizer.

    ``overrides`` maps node names to extra parameters (applied last, as in live runs).
    """
    overrides = overrides or {}
    nodes = graph.graph_nodes()
    values = {node.name: node_values(node, params_file, calibration, overrides.get(node.name))
              for node in nodes if node.executable in DECLARATIONS}
    return GraphValues(
        detector=values[DETECTOR], localizer=values[LOCALIZER],
        trackers=[values[node.name] for node in nodes
                  if node.executable == TRACKER_EXECUTABLE])


def tracker_overrides(params_file):
    """
    Per-node parameters the graph needs that the parameter file does not give.

    A tracker node beacon_tracker_<name> without beacon_name / beacon_colour in the file tracks
    beacon <name> in the colour the detector's parameters give it.
    """
    detector = node_values(graph.graph_node('beacon_detector'), params_file)
    names, colours = list(detector.beacon_names), list(detector.beacon_colours)
    table = {n: colours[3 * i:3 * i + 3] for i, n in enumerate(names)}
    overrides = {}
    for node in graph.graph_nodes():
        if node.executable != 'beacon_tracker':
            continue
        given = graph.resolved_parameters(node, graph.node_parameters(node, params_file))
        beacon = given.get('beacon_name', node.name[len('beacon_tracker_'):])
        section = {}
        if 'beacon_name' not in given:
            section['beacon_name'] = beacon
        if 'beacon_colour' not in given:
            if beacon not in table:
                raise ParameterError('no colour for beacon %s in the detector parameters' % beacon)
            section['beacon_colour'] = [float(c) for c in table[beacon]]
        if section:
            overrides[node.name] = section
    return overrides


def graph_setup(params_file=None, calibration=None):
    """(parameter file, overrides, GraphValues) of the graph run on bags, live or offline."""
    params_file = params_file or graph.default_params_file()
    overrides = tracker_overrides(params_file)
    return params_file, overrides, graph_values(params_file, calibration, overrides)


class OfflineGraph:
    """Detector, trackers and localizer cores, frame by frame; poses in ``results``."""

    def __init__(self, values):
        self.values = values
        self.localizer = LocalizerCore(values.localizer)
        self.tracking = TrackingGraph(values.detector, values.trackers, [self._to_localizer])
        self.results = []           # localizer_core.FrameResult, in the order they came out

    def process(self, stamp_ns, bgr, frame_id=''):
        """
        One frame through the whole graph.

        What the localizer said goes back to the detector and trackers before the next frame,
        as live: each pose (agv/pose) and each frame's status with the pose in it (what a live
        node holds its next frame for, so it predicts from this frame's pose too), through the
        same messages the localizer node publishes.
        """
        first = len(self.results)
        self.tracking.process(stamp_ns, bgr, frame_id)
        map_frame = self.values.localizer.map_frame
        for frame_result in self.results[first:]:
            pose = None
            if frame_result.ok:
                pose = pose_message(frame_result.result, ns_to_stamp(frame_result.stamp_ns),
                                    map_frame)
                self.tracking.on_robot_pose(pose)
            self.tracking.on_localizer_status(frame_status(frame_result, map_frame, pose))

    def on_odometry(self, msg):
        """Take an odometry message (nav_msgs/Odometry), as the live nodes do from odom."""
        self.tracking.on_odometry(msg)

    def finish(self):
        """Release what still waits (nothing does when every tracker answered every frame)."""
        self.results += self.localizer.flush(float('inf'))
        return self.results

    def poses(self):
        """{stamp ns: PoseResult} of every frame that gave a pose."""
        return {r.stamp_ns: r.result for r in self.results if r.ok}

    def _to_localizer(self, name, event, msg):
        now = self.tracking.now
        if event.kind == tracker_core.TRACK:
            try:
                stamp_ns, pixel, cov = track_measurement(
                    msg, self.values.localizer.default_pixel_sigma)
            except TrackError:
                self.results += self.localizer.on_absent(name, event.stamp_ns, now)
                return
            self.results += self.localizer.on_track(name, stamp_ns, pixel, cov, now,
                                                    track_pixel_velocity(msg))
        else:
            stamp_ns, state = status_state(msg, 'beacon_%s' % name)
            if state is not None:
                self.results += self.localizer.on_status(
                    name, stamp_ns, state, now, status_confidence(msg, 'beacon_%s' % name))


def run_bag(bag_path, values, progress=True):
    """Return the OfflineGraph of ``values`` run over a bag's camera images, finished."""
    from omni_common.bag_io import image_frames
    from omni_common.ground_truth import IMAGE_TOPIC
    offline = OfflineGraph(values)
    for bgr, stamp_ns in image_frames(bag_path, IMAGE_TOPIC, progress):
        offline.process(stamp_ns, bgr)
    offline.finish()
    return offline
