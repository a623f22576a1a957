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
