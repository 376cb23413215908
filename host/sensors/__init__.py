"""Drivers for the hand's sensors that the host reads directly: the OptoForce DAQ of the four
fingertips (`optoforce`) and the palm's skin cells (`skin`).

Both drivers follow the same conventions: a port that cannot be opened raises SensorError
with a one-line message; a reader thread turns bytes into samples and hands them to a
callback or to a bounded queue read through an iterator; nothing a device sends raises, and
everything dropped (bad frames, an unplugged port, a consumer too slow) is counted.
"""

import threading
import time

import numpy as np
import serial

from ..link.serial_link import Delivery, PortError, ReaderThread

SensorError = PortError  # a sensor port that cannot be opened or bound


def scale_array(value, rows, cols, what):
    """Counts per unit as a (rows, cols) array, from a number, one value per column (axis)
    or rows x cols values. Raises ValueError on a wrong shape or a value that is not > 0."""
    try:
        out = np.broadcast_to(np.asarray(value, dtype=float), (rows, cols)).copy()
    except (ValueError, TypeError):
        raise ValueError(
            "%s must be a number, %d values (one per axis) or %d x %d values, not %r"
            % (what, cols, rows, cols, value)
        ) from None
    if not np.all(np.isfinite(out) & (out > 0)):
        raise ValueError("%s must be positive counts per unit, not %r" % (what, value))
    return out


class SensorReader:
    """What the drivers share: the hand-over of samples (to `on_sample` in the reader thread,
    else to `samples()`), the `lost` flag a read error sets, the counters of both, and the
    lifecycle (start() in the subclass; close(), a context manager)."""

    def __init__(self, on_sample=None, queue_size=4096, clock=time.monotonic):
        self.clock = clock
        self.delivery = Delivery(on_sample, queue_size)
        self.read_errors = 0
        self._lock = threading.Lock()  # parser state vs. counters() from other threads
        self._thread = None
        self._closing = False
        self._lost = threading.Event()

    def close(self):
        self._closing = True
        thread, self._thread = self._thread, None
        if isinstance(thread, ReaderThread):
            try:
                thread.close()
            except (serial.SerialException, OSError):  # already gone; closing must not fail
                pass
        elif thread is not None:
            thread.join(timeout=2)
        self._after_close()

    def _after_close(self):
        """Release what start() opened besides the reader thread."""

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    @property
    def lost(self):
        """True once the port (or socket) failed: unplugged."""
        return self._lost.is_set()

    def _on_lost(self, exc):
        if exc is not None and not self._closing:
            self.read_errors += 1
            self._lost.set()

    def samples(self, timeout=None):
        """Yield samples until close() (or after `timeout` s without one)."""
        return self.delivery.iterate(lambda: self._closing or self.lost, timeout)

    def counters(self):
        with self._lock:
            c = self.parser.counters()
        c.update(
            samples_dropped=self.delivery.dropped,
            callback_errors=self.delivery.callback_errors,
            read_errors=self.read_errors,
        )
        return c
