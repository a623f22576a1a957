"""
The debug picture: a frame with its beacons' tracks, particles and states and the robot's pose.

``DebugView`` keeps the last few frames and what the trackers and the localizer said about
each (no rclpy); ``frame_to_draw`` picks the newest frame every beacon has reported on, at most
once per ``period`` seconds, and ``draw`` paints it: each tracked beacon's circle in its colour
with its name, state and confidence, its particles as dots, a lost or waiting beacon listed at
the top, and the pose (x, y, yaw and its standard deviations) or "no pose" at the bottom.
"""
import math
from collections import OrderedDict

import cv2
import numpy as np

TEXT = cv2.FONT_HERSHEY_SIMPLEX
WHITE, RED = (255, 255, 255), (60, 60, 255)


class DebugView:
    """A frame's tracker reports and the pose, kept for the last ``keep`` frames; no rclpy."""

    def __init__(self, colours, period, keep=8):
        """Keep ``colours`` {name: (b, g, r)}; draw one picture at most every ``period`` s."""
        self.colours = dict(colours)
        self.period = period
        self.keep = keep
        self.frames = OrderedDict()      # stamp ns -> {'image', 'tracks', 'status', 'particles'}
        self.poses = OrderedDict()       # stamp ns -> (x, y, yaw, (sx, sy, syaw))
        self.last_drawn = None           # monotonic time of the last picture
        self.drawn_stamp = None

    def _frame(self, stamp_ns):
        frame = self.frames.get(stamp_ns)
        if frame is None:
            frame = self.frames[stamp_ns] = {'image': None, 'tracks': {}, 'status': {},
                                             'particles': {}}
            while len(self.frames) > self.keep:
                self.frames.popitem(last=False)
        return frame

    def on_image(self, stamp_ns, bgr):
        self._frame(stamp_ns)['image'] = bgr

    def on_track(self, name, stamp_ns, u, v, radius):
        self._frame(stamp_ns)['tracks'][name] = (u, v, radius)

    def on_status(self, name, stamp_ns, state, confidence):
        self._frame(stamp_ns)['status'][name] = (state, confidence)

    def on_particles(self, name, stamp_ns, points):
        self._frame(stamp_ns)['particles'][name] = np.asarray(points, float).reshape(-1, 3)

    def on_pose(self, stamp_ns, x, y, yaw, covariance):
        sigmas = tuple(math.sqrt(max(covariance[i][i], 0.0)) for i in range(3))
        self.poses[stamp_ns] = (x, y, yaw, sigmas)
        while len(self.poses) > self.keep:
            self.poses.popitem(last=False)

    def frame_to_draw(self, now):
        """Return the newest complete frame's stamp when a picture is due, else None."""
        if self.last_drawn is not None and now - self.last_drawn < self.period:
            return None
        for stamp, frame in reversed(self.frames.items()):
            if stamp == self.drawn_stamp:
                return None
            if frame['image'] is not None and set(self.colours) <= set(frame['status']):
                return stamp
        return None

    def draw(self, stamp_ns, now):
        """Paint the frame ``stamp_ns`` (see the module docstring); returns the new image."""
        frame = self.frames[stamp_ns]
        image = np.array(frame['image'], dtype=np.uint8, copy=True)
        scale = max(image.shape[0], 200) / 800.0
        thickness = max(1, int(round(2 * scale)))
        notes = []
        for name, colour in self.colours.items():
            colour = tuple(int(c) for c in colour)
            for u, v, _ in frame['particles'].get(name, np.zeros((0, 3))):
                if np.isfinite(u) and np.isfinite(v):
                    cv2.circle(image, (int(round(u)), int(round(v))), 0, colour, -1)
            state, confidence = frame['status'].get(name, ('?', 0.0))
            track = frame['tracks'].get(name)
            if track is None:
                notes.append('%s %s' % (name, state))
                continue
            u, v, radius = track
            centre = (int(round(u)), int(round(v)))
            cv2.circle(image, centre, max(int(round(radius)), 2), colour, max(thickness, 2))
            cv2.drawMarker(image, centre, WHITE, cv2.MARKER_CROSS, 6, 1)
            cv2.putText(image, '%s %s %.2f' % (name, state, confidence),
                        (centre[0] + int(radius) + 4, centre[1]), TEXT, 0.5 * scale, colour,
                        thickness)
        line = int(22 * scale) + 4
        cv2.putText(image, 't %.3f s' % (stamp_ns * 1e-9), (6, line), TEXT, 0.5 * scale, WHITE,
                    thickness)
        if notes:
            cv2.putText(image, ', '.join(notes), (6, 2 * line), TEXT, 0.5 * scale, RED, thickness)
        pose = self.poses.get(stamp_ns)
        if pose is None:
            text, colour = 'no pose', RED
        else:
            x, y, yaw, (sx, sy, syaw) = pose
            text = 'x %.3f y %.3f m yaw %.1f deg (sd %.1f %.1f mm %.2f deg)' % (
                x, y, math.degrees(yaw), 1e3 * sx, 1e3 * sy, math.degrees(syaw))
            colour = WHITE
        cv2.putText(image, text, (6, image.shape[0] - 8), TEXT, 0.5 * scale, colour, thickness)
        self.last_drawn, self.drawn_stamp = now, stamp_ns
        return image
