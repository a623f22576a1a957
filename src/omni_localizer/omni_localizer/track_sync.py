"""
Group beacon tracks by image stamp (exact match) into frames for the solver (no rclpy).

A frame is complete once every beacon has either sent its track for that stamp or said (on its
status topic) that it is not tracking in that frame; a frame still incomplete ``timeout`` seconds
after its first message is released with what it has, so one silent tracker delays poses by at
most the timeout. Frames come out as soon as they are ready, so they may leave out of stamp order.

A tracker that was waiting or lost may still be initialised on that very frame by a detection
and publish its track afterwards. So a released frame the caller could not solve (it did not
call ``mark_solved``) is kept for a while: a late track re-opens it and it is released again.

A second track from one beacon for one frame means the stamps went back (a bag replayed again,
``replay --loop``): everything remembered is forgotten and the frame starts afresh, as ROS nodes
reset on a backward clock jump (``restarts`` counts them). A not-tracking status after a track
is no such sign: the executor may take a tracker's track before its earlier status.
"""
from collections import OrderedDict, deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class SyncedFrame:
    stamp_ns: int
    pixels: np.ndarray        # (N, 2), NaN where the beacon has no track
    pixel_cov: np.ndarray     # (N, 2, 2)
    valid: np.ndarray         # (N,) bool
    complete: bool            # every beacon answered (track or not-tracking status)
    first_seen: float         # arrival time of the frame's first message (s, caller's clock)


@dataclass
class _Pending:
    first_seen: float
    pixels: np.ndarray
    pixel_cov: np.ndarray
    answered: np.ndarray = field(default=None)


class TrackSynchronizer:
    def __init__(self, beacon_names, timeout=0.3, max_pending=50, remember=500):
        self.names = list(beacon_names)
        if len(set(self.names)) != len(self.names) or not self.names:
            raise ValueError('beacon names must be unique and non-empty: %r' % (self.names,))
        self._index = {name: i for i, name in enumerate(self.names)}
        self.timeout = float(timeout)
        self.max_pending = int(max_pending)
        self._pending = OrderedDict()          # stamp_ns -> _Pending, in arrival order
        self._released = deque(maxlen=remember)
        self._released_set = set()
        self._unsolved = OrderedDict()         # released, not solved: stamp_ns -> _Pending
        self._remember = int(remember)
        self._tracked = {}                     # stamp_ns -> bit mask of beacons that sent a track
        self.late_messages = 0
        self.reopened = 0
        self.restarts = 0
        self.frames_seen = 0                   # frames that got a first message
        self.frames_released = 0
        self.incomplete_released = 0           # released by timeout or overflow, not complete

    @property
    def pending_count(self):
        return len(self._pending)

    def add_track(self, name, stamp_ns, pixel, pixel_cov, now):
        """
        Add a beacon's (u, v) and 2x2 pixel covariance for the image with ``stamp_ns``.

        Returns False (and counts it) when that frame was already released.
        """
        self._restart_on_repeat(name, stamp_ns)
        entry = self._entry(name, stamp_ns, now, reopen=True)
        if entry is None:
            return False
        i = self._index[name]
        self._tracked[int(stamp_ns)] = self._tracked.get(int(stamp_ns), 0) | (1 << i)
        entry.pixels[i] = pixel
        entry.pixel_cov[i] = pixel_cov
        entry.answered[i] = True
        return True

    def add_absent(self, name, stamp_ns, now):
        """Record that the beacon's tracker saw this frame but is not tracking (lost / waiting)."""
        entry = self._entry(name, stamp_ns, now)
        if entry is None:
            return False
        entry.answered[self._index[name]] = True
        return True

    def _restart_on_repeat(self, name, stamp_ns):
        bit = 1 << self._index[name] if name in self._index else 0
        if not self._tracked.get(int(stamp_ns), 0) & bit:
            return
        self.restarts += 1
        self.incomplete_released += len(self._pending)
        for memory in (self._pending, self._released, self._released_set, self._unsolved,
                       self._tracked):
            memory.clear()

    def mark_solved(self, stamp_ns):
        """Mark the frame solved: later messages for it are late, not a reason to re-solve."""
        self._unsolved.pop(int(stamp_ns), None)

    def pop_ready(self, now):
        """Frames that are complete, timed out, or pushed out by the pending limit."""
        ready = []
        overflow = len(self._pending) - self.max_pending
        for stamp, entry in list(self._pending.items()):
            complete = bool(entry.answered.all())
            if complete or now - entry.first_seen >= self.timeout or overflow > 0:
                overflow -= 1
                ready.append(self._release(stamp, entry, complete))
        ready.sort(key=lambda frame: frame.stamp_ns)
        return ready

    def _entry(self, name, stamp_ns, now, reopen=False):
        if name not in self._index:
            raise KeyError('unknown beacon %r (known: %s)' % (name, ', '.join(self.names)))
        stamp_ns = int(stamp_ns)
        if stamp_ns in self._released_set:
            if reopen and stamp_ns in self._unsolved:
                entry = self._unsolved.pop(stamp_ns)
                self._released_set.discard(stamp_ns)
                self._pending[stamp_ns] = entry
                self.reopened += 1
                return entry
            if reopen:
                self.late_messages += 1
            return None
        entry = self._pending.get(stamp_ns)
        if entry is None:
            count = len(self.names)
            self.frames_seen += 1
            entry = _Pending(first_seen=now, pixels=np.full((count, 2), np.nan),
                             pixel_cov=np.full((count, 2, 2), np.nan),
                             answered=np.zeros(count, dtype=bool))
            self._pending[stamp_ns] = entry
        return entry

    def _release(self, stamp, entry, complete):
        del self._pending[stamp]
        self.frames_released += 1
        self.incomplete_released += not complete
        if len(self._released) == self._released.maxlen:
            self._released_set.discard(self._released[0])
            self._tracked.pop(self._released[0], None)
        self._released.append(stamp)
        self._released_set.add(stamp)
        self._unsolved[stamp] = entry
        while len(self._unsolved) > self._remember:
            self._unsolved.popitem(last=False)
        valid = np.all(np.isfinite(entry.pixels), axis=1)
        return SyncedFrame(stamp_ns=stamp, pixels=entry.pixels.copy(),
                           pixel_cov=entry.pixel_cov.copy(),
                           valid=valid, complete=complete, first_seen=entry.first_seen)
