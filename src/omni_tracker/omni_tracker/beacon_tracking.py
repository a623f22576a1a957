"""
One beacon's tracker: particle filter + sub-pixel refinement + a lost/recover state machine.

The particle filter gives robustness (occlusion, same-hue decoys, fast motion); alone its mean is
a few tenths to a few px off. Each frame the colour blob nearest the filter's mean is measured
(appearance.measure_centre, sub-pixel) and, when it is where the filter says, it is the published
centre and the particle cloud is pulled part of the way onto it. The tracker declares itself lost
when the colour evidence at its estimate stays low for a few frames (or the estimate leaves the
image) and waits for a detection to re-initialise it. No rclpy here.
"""
from dataclasses import dataclass

import numpy as np

from omni_common.params import ParamSpec, defaults_from
from omni_tracker.appearance import measure_centre
from omni_tracker.particle_filter import ColourParticleFilter

WAITING = 'waiting'
TRACKING = 'tracking'
LOST = 'lost'

# The beacon_tracker node declares these; TrackerConfig takes its defaults from them.
TRACKER_PARAMETERS = [
    ParamSpec('lost_confidence', 0.5, 'confidence below which a frame counts as a miss', 0.0, 1.0),
    ParamSpec('lost_after_frames', 2,
              'consecutive misses before the tracker declares itself lost', 1, 100),
    ParamSpec('refine', True, 'refine each estimate with a sub-pixel colour-blob centroid'),
    ParamSpec('refine_feedback', 0.5,
              'fraction of the refinement offset applied to the particles', 0.0, 1.0),
    ParamSpec('velocity_feedback', 0.3,
              "fraction of the refinement offset / dt applied to the particles' velocities "
              '(follows accelerating beacons in fast turns)', 0.0, 1.0),
    ParamSpec('motion_gate_growth', 0.5,
              "without a robot-motion prediction: when the beacon's blob is not where the "
              'particle filter says, it is searched this fraction of its move since the last '
              'frame farther out (the filter could not follow an acceleration: a fast turn, '
              'dropped frames); 0: no such search', 0.0, 10.0),
    ParamSpec('reinit_max_gap', 0.5, 'a re-detection within this many s of the last good '
              'estimate starts with the velocity the two positions imply', 0.0, 60.0),
    ParamSpec('nominal_dt', 0.1, 'frame interval assumed when stamps go backwards or jump (s)',
              0.001, 10.0),
    ParamSpec('max_dt', 1.0, 'largest frame interval taken from stamps (s)', 0.001, 60.0),
]


@dataclass
@defaults_from(TRACKER_PARAMETERS)
class TrackerConfig:
    lost_confidence: float
    lost_after_frames: int
    refine: bool
    refine_window: float = 2.0       # search half-size, in beacon radii
    refine_max_offset: float = 1.0   # accept a measurement within this many radii of the PF mean
    refine_feedback: float           # of (measurement - PF mean), applied to the cloud
    velocity_feedback: float
    motion_gate_growth: float
    reinit_max_gap: float
    nominal_dt: float
    max_dt: float

    def validate(self):
        if not 0 <= self.lost_confidence <= 1:
            raise ValueError('lost_confidence must be in [0, 1]')
        if self.lost_after_frames < 1:
            raise ValueError('lost_after_frames must be >= 1')
        if not 0 <= self.refine_feedback <= 1:
            raise ValueError('refine_feedback must be in [0, 1]')
        if not 0 <= self.velocity_feedback <= 1:
            raise ValueError('velocity_feedback must be in [0, 1]')
        if not self.motion_gate_growth >= 0:
            raise ValueError('motion_gate_growth must be >= 0')
        if not self.reinit_max_gap >= 0:
            raise ValueError('reinit_max_gap must be >= 0')
        if not 0 < self.nominal_dt <= self.max_dt:
            raise ValueError('need 0 < nominal_dt <= max_dt')
        return self


@dataclass
class TrackOutput:
    state: str
    u: float = float('nan')
    v: float = float('nan')
    radius: float = float('nan')
    du: float = 0.0                    # px/s
    dv: float = 0.0
    dradius: float = 0.0
    covariance: np.ndarray = None      # 2x2 px^2
    radius_variance: float = 0.0
    confidence: float = 0.0
    ess: float = 0.0
    refined: bool = False

    @property
    def tracking(self):
        return self.state == TRACKING


class BeaconTracker:
    def __init__(self, appearance, filter_config=None, config=None, seed=0):
        self.appearance = appearance
        self.config = (config or TrackerConfig()).validate()
        self.filter = ColourParticleFilter(filter_config, seed=seed)
        self.state = WAITING
        self.last_stamp = None
        self.last_output = None
        self.last_good = None            # (stamp, u, v) of the last on-target estimate
        self.last_measured = None        # (stamp, u, v) of the last measured (refined) centre
        self.measured_velocity = (0.0, 0.0)   # px/s between the last two measured centres
        self.misses = 0

    def initialise(self, bgr, stamp, u, v, radius):
        """
        (Re)start on a detection at (u, v, radius) in the frame stamped ``stamp`` (s).

        A re-detection shortly after the track was lost starts with the velocity the jump from the
        last good estimate implies: a beacon lost because it accelerated (fast turns) would
        otherwise be lost again on the next frame.
        """
        velocity = (0.0, 0.0)
        if self.last_good is not None:
            gap = stamp - self.last_good[0]
            if 0 < gap <= self.config.reinit_max_gap:
                velocity = self._implied_velocity(self.last_good[1:], (u, v), gap)
        self.filter.initialise(bgr, u, v, radius, velocity=velocity)
        self.state = TRACKING
        self.last_stamp = stamp
        self.misses = 0
        # the start's centre is as good as the blob measured there, like every later frame's
        measured = measure_centre(bgr, self.appearance, u, v,
                                  search_radius=self.config.refine_window * radius + 2)
        covariance = measured.covariance if measured is not None else np.eye(2) * 0.25
        self.last_output = TrackOutput(state=TRACKING, u=u, v=v, radius=radius,
                                       du=velocity[0], dv=velocity[1],
                                       covariance=covariance, confidence=1.0,
                                       ess=float(self.filter.config.n_particles))
        self.last_good = (stamp, u, v)
        self.last_measured = (stamp, u, v)
        self.measured_velocity = tuple(float(c) for c in velocity)
        return self.last_output

    def update(self, bgr, stamp, prediction=None):
        """
        Track into a new frame; returns TrackOutput (state WAITING/LOST carry no estimate).

        ``prediction`` (Prediction) is where the robot's motion puts the beacon in this frame:
        the beacon's colour blob nearest it within its gate (else the predicted pixel itself)
        is where the particle cloud goes before it is weighted, and an estimate that ends up
        outside the gate is a miss. When neither the gate nor the refinement finds the beacon's
        blob the beacon is lost at once: the prediction says where it must be, and a track of
        the particles alone would be a guess the localizer would trust.
        """
        cfg = self.config
        if self.state != TRACKING:
            return TrackOutput(state=self.state)
        dt = stamp - self.last_stamp if self.last_stamp is not None else cfg.nominal_dt
        if not (0 < dt <= cfg.max_dt):
            dt = cfg.nominal_dt
        self.last_stamp = stamp
        anchor, anchor_sigma, anchored = None, 0.0, False
        if prediction is not None:
            anchor, anchor_sigma, anchored = prediction.anchor(bgr, self.appearance)
        est = self.filter.step(bgr, dt, anchor, anchor_sigma)
        u, v, du, dv, _ = est.state
        radius = est.radius
        covariance = est.covariance[0:2, 0:2]
        refined = False
        if cfg.refine:
            m = measure_centre(bgr, self.appearance, u, v,
                               search_radius=cfg.refine_window * radius + 2)
            # the blob must be where the filter says: within its radius of the filter's mean,
            # or contain the mean (a track started on a partly hidden beacon is small when the
            # whole beacon shows again)
            if m is not None and np.hypot(m.u - u, m.v - v) \
                    <= cfg.refine_max_offset * max(radius, m.radius) + 1.0:
                refined = True
                self.filter.shift(cfg.refine_feedback * (m.u - u), cfg.refine_feedback * (m.v - v),
                                  cfg.velocity_feedback * (m.u - u) / dt,
                                  cfg.velocity_feedback * (m.v - v) / dt)
                u, v, radius = m.u, m.v, m.radius
                covariance = m.covariance
        confidence = float(np.clip(est.rho, 0.0, 1.0))
        if cfg.refine and not refined and prediction is None:
            found = self._search_motion_gate(bgr, dt, u, v, radius)
            if found is not None:
                m, confidence, (du, dv) = found
                refined = True
                u, v, radius = m.u, m.v, m.radius
                covariance = m.covariance
        height, width = bgr.shape[:2]
        in_image = 0 <= u < width and 0 <= v < height
        if not in_image:
            confidence = 0.0
        # A blob measured where the filter says vouches for a histogram that looks off (motion
        # blur smears the colour), down to half the threshold.
        off_prediction = prediction is not None and not prediction.contains(u, v)
        if off_prediction or confidence < (0.5 * cfg.lost_confidence if refined
                                           else cfg.lost_confidence):
            self.misses += 1
        else:
            self.misses = 0
        unseen = prediction is not None and not (anchored or refined)
        if self.misses >= cfg.lost_after_frames or not in_image or unseen:
            self.state = LOST
            self.last_output = TrackOutput(state=LOST, u=u, v=v, radius=radius,
                                           confidence=confidence,
                                           ess=est.ess)
            return self.last_output
        previous = self.last_output
        dradius = 0.0
        if previous is not None and np.isfinite(previous.radius):
            dradius = (radius - previous.radius) / dt
        self.last_output = TrackOutput(state=TRACKING, u=float(u), v=float(v),
                                       radius=float(radius),
                                       du=float(du), dv=float(dv), dradius=float(dradius),
                                       covariance=np.asarray(covariance, float),
                                       radius_variance=float(est.covariance[4, 4]
                                                             * self.filter.base_radius ** 2),
                                       confidence=confidence, ess=est.ess, refined=refined)
        if confidence >= cfg.lost_confidence and not off_prediction:
            self.last_good = (stamp, float(u), float(v))
        if refined:
            self._note_measured(stamp, float(u), float(v))
        return self.last_output

    def _note_measured(self, stamp, u, v):
        # the speed the measured centres show: the particles' velocity is poorly known after a
        # long gap (their acceleration noise spreads it), the measured move is not
        if self.last_measured is not None:
            gap = stamp - self.last_measured[0]
            if 0 < gap <= self.config.max_dt:
                self.measured_velocity = ((u - self.last_measured[1]) / gap,
                                          (v - self.last_measured[2]) / gap)
        self.last_measured = (stamp, u, v)

    def _search_motion_gate(self, bgr, dt, u, v, radius):
        """
        Find the blob of a beacon the filter lost in a fast move: (measurement, rho, velocity).

        The particles follow a constant pixel velocity: a beacon that turned with the robot, or
        moved on over dropped frames, can be farther from the filter's mean than the
        refinement accepts while the filter still has it in view. The gate grows with the
        beacon's move in a frame interval (at the filter's speed or the measured centres', the
        larger: the unmodelled acceleration grows with the motion). The blob nearest the mean
        within it is taken, or else the one nearest where the measured centres' velocity
        leads, when it is the beacon's size and its colour histogram matches the reference as
        well as a tracked beacon must. The particles then start afresh there (the cloud that
        missed it is spread wide or elsewhere), moving as the beacon did since the last frame;
        the reference histogram stays. None: not found.
        """
        # only a tracking update calls this: the last output is a tracking one
        cfg, previous = self.config, self.last_output
        if cfg.motion_gate_growth <= 0:
            return None
        move = max(float(np.hypot(previous.du, previous.dv)),
                   float(np.hypot(*self.measured_velocity))) * dt
        gate = cfg.refine_max_offset * radius + 1.0 + cfg.motion_gate_growth * move
        # around the filter's mean, then where the measured centres' velocity leads (a cloud
        # that followed a wrong velocity or a decoy's colour has its mean elsewhere)
        guesses = [(u, v)]
        if self.last_measured is not None:
            guesses.append((self.last_measured[1] + self.measured_velocity[0] * dt,
                            self.last_measured[2] + self.measured_velocity[1] * dt))
        found = None
        for guess_u, guess_v in guesses:
            found = self._beacon_blob(bgr, guess_u, guess_v, gate, radius)
            if found is not None:
                break
        if found is None:
            return None
        m, rho = found
        # the velocity the move from the last frame implies, the scale the blob's size
        velocity = self._implied_velocity((previous.u, previous.v), (m.u, m.v), dt)
        self.filter.restart_at(m.u, m.v, velocity, scale=m.radius / self.filter.base_radius)
        return m, rho, velocity

    def _implied_velocity(self, start, end, dt):
        """Return the velocity (px/s) of a move from ``start`` to ``end`` in dt s, clipped."""
        limit = self.filter.config.max_speed
        return tuple(float(np.clip((new - old) / dt, -limit, limit))
                     for new, old in zip(end, start))

    def _beacon_blob(self, bgr, u, v, gate, radius):
        """Return the beacon-sized, beacon-coloured blob nearest (u, v) in ``gate``, (m, rho)."""
        m = measure_centre(bgr, self.appearance, u, v, search_radius=gate)
        if m is None or np.hypot(m.u - u, m.v - v) > gate:
            return None
        scale, base = self.filter.config, self.filter.base_radius
        if not scale.min_scale * base <= m.radius <= scale.max_scale * base:
            return None
        rho = self.filter.similarity(bgr, m.u, m.v, radius)
        return (m, rho) if rho >= self.config.lost_confidence else None

    def particles(self):
        return None if self.filter.particles is None else self.filter.particles.copy()
