"""
Where the beacons are in the next frame: one rigid robot motion predicts both (issue 11, item 1).

The localizer's published poses (``/agv/pose``: x, y, yaw at image stamps) give the robot's
velocity by finite differences of the two newest (or ``/odom``'s body twist, when published and
recent, replaces it). The newest pose is extrapolated to a frame's stamp at constant body
velocity and turn rate (the chord of a constant-curvature arc points along the mid heading), and
each beacon of the map is projected through the calibrated camera model: a beacon on a turning
robot moves on a curve in the image, which the trackers' own constant pixel-velocity model
cannot follow at 6 rad/s. The trackers re-centre their particles on the prediction, the detector
searches a gate around it before the full frame.

Only information older than the frame is used, and only what has surely arrived, so a frame
gets the same prediction however the messages interleave: poses stamped before the node's
previous frame, and the previous frame's own pose once the localizer's word on that frame (its
per-frame status, which carries the pose it published: omni_common.frame_status) is in. A node
holds a frame until that word arrives (``LocalizerFeedback``: bounded by ``feedback_timeout``),
so it predicts one frame ahead, not two. No rclpy here.
"""
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from omni_common.angles import wrap_angle
from omni_common.mounting import Mounting
from omni_common.params import ParamSpec

# The trackers and the detector declare these.
PREDICTION_PARAMETERS = [
    ParamSpec('use_prediction', True, "predict the beacons' pixels from the robot's published "
              'poses (agv/pose) and odometry (odom); false: pixel motion only'),
    ParamSpec('prediction_max_age', 0.35, 'a pose older than this before the frame predicts '
              'nothing, and two poses further apart give no velocity, s', 0.0, 10.0),
    ParamSpec('prediction_sigma', 3.0, 'spread of the particles around the predicted pixel '
              '(prediction error from the unmodelled acceleration), px', 0.0, 100.0),
    ParamSpec('prediction_gate', 20.0, 'a beacon measured farther than this from its predicted '
              'pixel (plus prediction_gate_growth of the predicted move) is not it; the detector '
              'searches this far around the prediction first, px', 1.0, 1000.0),
    ParamSpec('prediction_gate_growth', 0.5, "fraction of the beacon's predicted move since the "
              'newest pose added to the gate (the unmodelled acceleration grows with the motion)',
              0.0, 10.0),
    ParamSpec('feedback_timeout', 0.5, "a frame to predict waits at most this long (steady "
              "clock) for the localizer's word on the node's previous frame (its pose status), "
              'then is predicted from the older poses; after a timeout the node waits again only '
              'once the localizer answers again; 0: never wait (predict two frames ahead), s',
              0.0, 10.0),
]


# frames whose localizer answer is remembered (a node needs its previous frame's)
ANSWERS_KEPT = 32


def beacon_pixels(camera_model, beacons, lens_height, pose, lens_offset=(0.0, 0.0)):
    """
    Return the (N, 2) pixels of the (N, 3) map points ``beacons`` seen from (x, y, yaw).

    The lens is at ``lens_offset`` (x, y) in base_link; ``camera_model`` maps rays in the
    levelled optical frame (a MountedCamera for a tilted lens).
    """
    x, y, yaw = Mounting(lens_offset_x=lens_offset[0], lens_offset_y=lens_offset[1]).lens_pose(
        *pose)
    beacons = np.asarray(beacons, dtype=float).reshape(-1, 3)
    dx, dy = beacons[:, 0] - x, beacons[:, 1] - y
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    forward = cos_yaw * dx + sin_yaw * dy         # base_link x
    left = -sin_yaw * dx + cos_yaw * dy           # base_link y
    # optical frame: x = base +y (image right), y = base -x (image down), z up
    rays = np.stack([left, -forward, beacons[:, 2] - lens_height], axis=1)
    return camera_model.ray_to_pixel(rays)


class MotionPredictor:
    """Poses and odometry in; the robot pose and the beacons' pixels at a frame's stamp out."""

    def __init__(self, camera_model, names, positions, lens_height, max_age,
                 lens_offset=(0.0, 0.0)):
        self.model = camera_model
        self.lens_offset = tuple(float(v) for v in lens_offset)
        self.names = list(names)
        self.positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        self.lens_height = float(lens_height)
        self.max_age_ns = int(round(max_age * 1e9))
        self.poses = deque(maxlen=8)       # (stamp ns, x, y, yaw), stamps increasing
        self.odometry = deque(maxlen=8)    # (stamp ns, vx, vy, wz) body frame
        self.answered = deque(maxlen=ANSWERS_KEPT)   # frames the localizer has answered
        self.cutoff_ns = None              # pixels_at's before_ns while it runs
        self.through_ns = None             # pixels_at's poses_through_ns while it runs

    def restart(self):
        """Forget every pose, twist and answer (stamps went back)."""
        self.poses.clear()
        self.odometry.clear()
        self.answered.clear()

    def mark_answered(self, stamp_ns):
        """
        Note that the localizer's final word on the frame ``stamp_ns`` is in.

        Every pose the localizer published up to that frame is then held (each came with its
        frame's status, on one ordered topic), so that frame's pose may predict the next one.
        """
        if int(stamp_ns) not in self.answered:
            self.answered.append(int(stamp_ns))

    def has_answer(self, stamp_ns):
        """Whether the localizer's final word on the frame ``stamp_ns`` is in."""
        return stamp_ns is not None and int(stamp_ns) in self.answered

    def on_pose(self, stamp_ns, x, y, yaw):
        """Take a published pose (map frame) for the image stamped ``stamp_ns``."""
        if not all(math.isfinite(c) for c in (x, y, yaw)):
            return
        if self.poses and stamp_ns <= self.poses[-1][0]:
            if stamp_ns < self.poses[-1][0] - self.max_age_ns:
                self.poses.clear()            # stamps jumped back: a new run
            else:
                # a frame solved out of order (too old to matter), or a pose already held (it
                # comes on agv/pose and in the localizer's status)
                return
        self.poses.append((int(stamp_ns), float(x), float(y), float(yaw)))

    def on_odometry(self, stamp_ns, vx, vy, wz):
        """Take odometry's body twist (m/s, m/s, rad/s) stamped ``stamp_ns``."""
        if not all(math.isfinite(c) for c in (vx, vy, wz)):
            return
        if self.odometry and stamp_ns < self.odometry[-1][0]:
            self.odometry.clear()
        self.odometry.append((int(stamp_ns), float(vx), float(vy), float(wz)))

    def _before(self, entries, stamp_ns, through_ns=None):
        limit = stamp_ns if self.cutoff_ns is None else min(stamp_ns, self.cutoff_ns)
        if through_ns is not None:
            limit = max(limit, min(stamp_ns, through_ns + 1))
        return [e for e in entries if e[0] < limit]

    def _recent(self, entries, stamp_ns, through_ns=None):
        return [e for e in self._before(entries, stamp_ns, through_ns)
                if stamp_ns - e[0] <= self.max_age_ns]

    def velocity(self, stamp_ns):
        """Return the body twist (vx, vy, wz) the robot has before ``stamp_ns``, or None."""
        twists = self._recent(self.odometry, stamp_ns)
        if twists:
            return twists[-1][1:]
        poses = self._before(self.poses, stamp_ns, self.through_ns)
        if len(poses) < 2 or poses[-1][0] - poses[-2][0] > self.max_age_ns:
            return None
        (t0, x0, y0, yaw0), (t1, x1, y1, yaw1) = poses[-2], poses[-1]
        dt = (t1 - t0) * 1e-9
        turn = wrap_angle(yaw1 - yaw0)
        mid = yaw0 + 0.5 * turn
        vx_map, vy_map = (x1 - x0) / dt, (y1 - y0) / dt
        return (math.cos(mid) * vx_map + math.sin(mid) * vy_map,
                -math.sin(mid) * vx_map + math.cos(mid) * vy_map, turn / dt)

    def pose_at(self, stamp_ns):
        """Return the (x, y, yaw) predicted for the frame ``stamp_ns``, or None."""
        poses = self._recent(self.poses, stamp_ns, self.through_ns)
        velocity = self.velocity(stamp_ns) if poses else None
        if velocity is None:
            return None
        t1, x1, y1, yaw1 = poses[-1]
        dt = (stamp_ns - t1) * 1e-9
        vx, vy, wz = velocity
        mid = yaw1 + 0.5 * wz * dt
        return (x1 + (math.cos(mid) * vx - math.sin(mid) * vy) * dt,
                y1 + (math.sin(mid) * vx + math.cos(mid) * vy) * dt,
                wrap_angle(yaw1 + wz * dt))

    def pixels_at(self, stamp_ns, before_ns=None, poses_through_ns=None):
        """
        {name: (u, v, move)} predicted for the frame ``stamp_ns`` ({} when nothing predicts).

        ``move`` is how far (px) the prediction moved the beacon from where the newest pose saw it.
        ``before_ns``: only poses and twists stamped before it are used (the caller's previous
        frame: in a lockstep replay that frame's pose and the next image come from two processes
        and may arrive in either order, the poses of older frames have always arrived).
        ``poses_through_ns``: poses stamped up to it (included) are used too (the caller has the
        localizer's word on that frame, with its pose if it gave one). Odometry keeps to
        ``before_ns``: nothing says when a twist has arrived.
        """
        self.cutoff_ns, self.through_ns = before_ns, poses_through_ns
        try:
            return self._pixels_at(stamp_ns)
        finally:
            self.cutoff_ns = self.through_ns = None

    def _pixels_at(self, stamp_ns):
        pose = self.pose_at(stamp_ns)
        if pose is None:
            return {}
        newest = self._recent(self.poses, stamp_ns, self.through_ns)[-1][1:]
        pixels = beacon_pixels(self.model, self.positions, self.lens_height, pose,
                               self.lens_offset)
        before = beacon_pixels(self.model, self.positions, self.lens_height, newest,
                               self.lens_offset)
        moves = np.hypot(*(pixels - before).T)
        return {name: (float(u), float(v), float(move))
                for name, (u, v), move in zip(self.names, pixels, moves)
                if math.isfinite(u) and math.isfinite(v) and math.isfinite(move)}


class PredictionInputs:
    """What a core with a ``predictor`` (a MotionPredictor, or None: prediction off) takes in."""

    predictor = None

    def on_pose(self, stamp_ns, x, y, yaw):
        """Take the robot's published pose (map frame) for the image stamped ``stamp_ns``."""
        if self.predictor is not None:
            self.predictor.on_pose(stamp_ns, x, y, yaw)

    def on_odometry(self, stamp_ns, vx, vy, wz):
        """Take odometry's body twist stamped ``stamp_ns`` (replaces the poses' velocity)."""
        if self.predictor is not None:
            self.predictor.on_odometry(stamp_ns, vx, vy, wz)

    def on_feedback(self, stamp_ns, pose=None):
        """Take the localizer's status of the frame ``stamp_ns``: its pose (x, y, yaw), or None."""
        if pose is not None:
            self.on_pose(stamp_ns, *pose)

    def on_final(self, stamp_ns):
        """Note that the frame ``stamp_ns`` is finished: the localizer's last word on it is in."""
        if self.predictor is not None:
            self.predictor.mark_answered(stamp_ns)


class FeedbackWait:
    """
    The one frame a node holds until the localizer's word on its previous frame (no rclpy).

    The node asks ``should_hold`` for a new frame (the core says which frame's word it lacks);
    a held frame is released by ``on_answer`` for that frame (it is finished: the localizer's
    final word on it is in), by ``time_out`` (the node's timer, ``timeout`` s after the hold),
    or by ``release_late`` when a newer frame comes: the graph is behind, and the held frame
    goes on predicted from the older poses, as after a timeout. Dropping it instead (as this
    did before) left each tracker with its own frames when the round trip took more than a
    frame period: the localizer then had both beacons on few frames (a multi-process graph at
    60 Hz posed 23 frames of 320). After a timeout nothing is held until the localizer answers
    again (a localizer that stopped answering costs one timeout, not one per frame).
    """

    def __init__(self, timeout):
        """Hold frames at most ``timeout`` s (0: never hold)."""
        self.timeout = float(timeout)
        self.pending = None           # (awaited stamp ns, payload)
        self.quiet = False
        self.counts = {'feedback_waits': 0, 'feedback_timeouts': 0, 'feedback_late': 0}

    def should_hold(self, awaited_ns, localizer_present):
        """Whether to hold a frame that lacks the word on ``awaited_ns`` (None: lacks nothing)."""
        return (awaited_ns is not None and self.timeout > 0.0 and bool(localizer_present)
                and not self.quiet)

    def hold(self, awaited_ns, payload):
        """Hold ``payload`` (nothing is held) for the word on ``awaited_ns``; the wait starts."""
        assert self.pending is None, 'release the held frame first'
        self.counts['feedback_waits'] += 1
        self.pending = (int(awaited_ns), payload)

    def release_late(self):
        """Give up waiting for the held frame (a newer one came); return its payload, or None."""
        if self.pending is None:
            return None
        self.counts['feedback_late'] += 1
        payload, self.pending = self.pending[1], None
        return payload

    def on_answer(self, stamp_ns):
        """Take the final word on ``stamp_ns``; return the payload it releases, or None."""
        self.quiet = False
        if self.pending is None or self.pending[0] != int(stamp_ns):
            return None
        payload, self.pending = self.pending[1], None
        return payload

    def time_out(self):
        """End the wait without the word; return the held payload (counted), or None."""
        if self.pending is None:
            return None
        self.counts['feedback_timeouts'] += 1
        self.quiet = True
        payload, self.pending = self.pending[1], None
        return payload


def predictor_from_parameters(p):
    """Build the MotionPredictor of a node's parameters, or None when use_prediction is off."""
    if not p.use_prediction:
        return None
    from omni_calib.camera_params import mounted_camera_from_parameters, mounting_from_parameters
    from omni_common.beacon_map import beacon_map_from_parameters
    names, positions = beacon_map_from_parameters(p)
    return MotionPredictor(mounted_camera_from_parameters(p), names, positions, p.lens_height,
                           p.prediction_max_age, mounting_from_parameters(p).offset)


@dataclass(frozen=True)
class Prediction:
    """One beacon's predicted pixel in one frame, with the particle spread and the search gate."""

    u: float
    v: float
    sigma: float       # px, spread of the cloud around the anchor
    gate: float        # px, farthest a measurement may be from (u, v)

    def contains(self, u, v):
        """Whether (u, v) lies inside the gate."""
        return math.hypot(u - self.u, v - self.v) <= self.gate

    def anchor(self, bgr, appearance):
        """
        Return ((u, v), sigma, found): where the particle cloud goes in this frame.

        The beacon's colour blob nearest the predicted pixel within the gate (what the robot's
        motion could not predict, its acceleration, is measured; ``found`` True), else the
        predicted pixel with the spread widened to the gate's third.
        """
        from omni_tracker.appearance import measure_centre
        m = measure_centre(bgr, appearance, self.u, self.v, search_radius=self.gate)
        if m is not None and self.contains(m.u, m.v):
            return (m.u, m.v), self.sigma, True
        return (self.u, self.v), max(self.sigma, self.gate / 3.0), False


def make_prediction(pixel, p):
    """Return the Prediction of a pixels_at entry (u, v, move) under the parameters ``p``."""
    u, v, move = pixel
    return Prediction(u, v, p.prediction_sigma,
                      p.prediction_gate + p.prediction_gate_growth * move)
