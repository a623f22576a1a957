"""
builtin_interfaces/Time <-> integer nanoseconds / float seconds: the one conversion.

Nanoseconds are exact and are what stamps are matched by (image stamp = track stamp = pose stamp).
"""
import math

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp):
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns):
    from builtin_interfaces.msg import Time
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_seconds(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


def seconds_to_stamp(seconds):
    from builtin_interfaces.msg import Time
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=min(int(round((seconds - sec) * 1e9)), NS_PER_S - 1))


def _stamp_parameters():
    from omni_common.params import ParamSpec
    return [ParamSpec('max_stamp_future', 60.0,
                      'messages stamped more than this ahead of the node clock are ignored and '
                      'counted (stamps_future in /diagnostics), s; 0: no limit', 0.0, 1.0e9)]


# declared by the nodes whose outputs carry their inputs' stamps (trackers, localizer)
STAMP_PARAMETERS = _stamp_parameters()


class AbsurdStamps:
    """
    Recognise stamps no sensor message can carry, as ROS nodes ignore them (counted).

    Absurd: zero (an unset header) or more than ``max_future_ns`` ahead of the node clock (a
    clock at 0, e.g. sim time before the first /clock, checks nothing). Stamps in the past are
    never absurd: a replayed bag is stamped when it was recorded. A stamp that goes back is a
    clock jump, which each node handles by restarting its history.
    """

    def __init__(self, max_future_ns):
        self.max_future_ns = int(max_future_ns)
        self.counts = {'stamps_zero': 0, 'stamps_future': 0}

    @classmethod
    def from_parameters(cls, values):
        """Build from the STAMP_PARAMETERS values (seconds)."""
        return cls(values.max_stamp_future * NS_PER_S)

    def reason(self, stamp_ns, now_ns):
        """Return why ``stamp_ns`` is absurd (and count it), or '' when it is usable."""
        if stamp_ns <= 0:
            self.counts['stamps_zero'] += 1
            return 'stamp %d is zero (header not set)' % stamp_ns
        if self.max_future_ns and now_ns > 0 and stamp_ns - now_ns > self.max_future_ns:
            self.counts['stamps_future'] += 1
            return 'stamp %.3f s is %.3f s ahead of the node clock' % (
                stamp_ns / NS_PER_S, (stamp_ns - now_ns) / NS_PER_S)
        return ''

    def ignore(self, stamp_ns, node, diagnostics, what):
        """
        Return True when a node should drop the message ``what`` stamped ``stamp_ns``.

        The reason goes to the node's bad-input report (throttled log + /diagnostics) and the
        counts into its diagnostics values.
        """
        reason = self.reason(stamp_ns, node.get_clock().now().nanoseconds)
        if reason:
            diagnostics.bad_input('%s ignored: %s' % (what, reason))
            diagnostics.update(**self.counts)
        return bool(reason)
