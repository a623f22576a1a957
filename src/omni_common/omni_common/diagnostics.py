"""Periodic /diagnostics status for a node, and the one way nodes report bad input."""
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def make_status(name, level, message, hardware_id='', values=None):
    status = DiagnosticStatus(name=name, level=level, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=_format(v)) for k, v in (values or {}).items()]
    return status


def _format(value):
    if isinstance(value, float):
        return '%.6g' % value
    return str(value)


class DiagnosticsReporter:
    """
    Publishes one DiagnosticStatus for the node every ``period`` seconds on /diagnostics.

    ``set()`` records the node's own view of its health; ``bad_input()`` counts a rejected input,
    logs it (throttled), and holds the level at WARN for ``bad_input_hold`` seconds after the last
    one, so a field engineer watching ``ros2 topic echo /diagnostics`` sees it.
    """

    def __init__(self, node, name, hardware_id='', period=1.0, bad_input_hold=5.0,
                 log_throttle=5.0):
        from omni_common.qos import RELIABLE_QOS
        self._node = node
        self.name = name
        self.hardware_id = hardware_id
        self._level = OK
        self._message = 'starting'
        self._values = {}
        self._bad_input_count = 0
        self._last_bad_reason = ''
        self._last_bad_time = None
        self._bad_input_hold = bad_input_hold
        self._log_throttle = log_throttle
        self._publisher = node.create_publisher(DiagnosticArray, 'diagnostics', RELIABLE_QOS)
        self._timer = node.create_timer(period, self.publish)

    @property
    def bad_input_count(self):
        return self._bad_input_count

    def set(self, level, message, **values):
        self._level = level
        self._message = message
        self._values.update(values)

    def update(self, **values):
        self._values.update(values)

    def bad_input(self, reason):
        self._bad_input_count += 1
        self._last_bad_reason = reason
        self._last_bad_time = time.monotonic()
        self._node.get_logger().warning('bad input (%d so far): %s'
                                        % (self._bad_input_count, reason),
                                        throttle_duration_sec=self._log_throttle)

    def status(self):
        level, message = self._level, self._message
        recent_bad = (self._last_bad_time is not None
                      and time.monotonic() - self._last_bad_time < self._bad_input_hold)
        if recent_bad and level < WARN:
            level, message = WARN, 'bad input: %s' % self._last_bad_reason
        values = dict(self._values)
        values['bad_input_count'] = self._bad_input_count
        if self._last_bad_reason:
            values['last_bad_input'] = self._last_bad_reason
        return make_status(self.name, level, message, self.hardware_id, values)

    def publish(self):
        array = DiagnosticArray()
        array.header.stamp = self._node.get_clock().now().to_msg()
        array.status = [self.status()]
        self._publisher.publish(array)
