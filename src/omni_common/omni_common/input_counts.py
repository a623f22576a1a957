"""
Per-node frame counters: received, processed and dropped, for /diagnostics (no rclpy).

A subscription callback that takes the message info (``callback(msg, info)``, both required:
rclpy passes the info only to a callback that cannot be called with the message alone) gets the
publisher's sequence number; a jump in it is a message that never reached the callback, lost
in transport or pushed out of a full queue. A backward jump is a new publisher (a restarted
replay) and starts counting afresh. Frames lost after the last one received cannot be seen here;
the sender's own count tells those apart.
"""


class InputCounts:
    """Count the frames one input stream delivered, handled and lost on the way."""

    def __init__(self, prefix='frames_'):
        self.prefix = prefix
        self.received = 0
        self.processed = 0
        self.dropped = 0
        self._last_sequence = None

    def on_received(self, info=None):
        """Count one delivered message; ``info`` is rclpy's message-info dict (or None)."""
        self.received += 1
        sequence = (info or {}).get('publication_sequence_number') or 0
        if sequence <= 0:
            return
        if self._last_sequence is not None and sequence > self._last_sequence + 1:
            self.dropped += sequence - self._last_sequence - 1
        self._last_sequence = sequence

    def on_processed(self, count=1):
        """Count frames the node finished with (its output for them is out)."""
        self.processed += count

    def values(self):
        """Key-values for a diagnostics status."""
        return {self.prefix + 'received': self.received,
                self.prefix + 'processed': self.processed,
                self.prefix + 'dropped': self.dropped}
