"""Serial links shared by every host-side reader (the spike receiver, the sensor drivers):
a reader thread that survives a vanished port, the protocol object it feeds, and the bounded
hand-over of samples to the user."""

import os
import queue

import serial
import serial.threaded


class PortError(Exception):
    """A serial port or socket that cannot be opened or bound; str() is one line for the
    user."""


def reason(exc):
    """The short reason of an OS or pyserial error ("No such file or directory")."""
    errno = getattr(exc, "errno", None)
    if errno:
        return os.strerror(errno)
    return str(exc) or type(exc).__name__


def open_serial(port, baud, what):
    """Open `port` (a device path or a pyserial URL) with pyserial, or raise PortError."""
    try:
        link = serial.serial_for_url(port, baudrate=baud, timeout=0.05)
        link.reset_input_buffer()  # bytes queued before we opened belong to no one
    except (serial.SerialException, OSError, ValueError) as exc:
        raise PortError("cannot open %s port %s: %s" % (what, port, reason(exc))) from None
    return link


class ReaderThread(serial.threaded.ReaderThread):
    """pyserial's reader thread, except that an OSError ends it too, through the protocol's
    connection_lost: on a vanished port `in_waiting` (an ioctl) raises OSError, which
    pyserial's own loop does not catch, and the thread would die with a traceback."""

    def run(self):
        self.protocol = self.protocol_factory()
        self.protocol.connection_made(self)
        self._connection_made.set()
        error = None
        while self.alive and self.serial.is_open:
            try:
                data = self.serial.read(self.serial.in_waiting or 1)
            except (serial.SerialException, OSError) as exc:
                error = exc
                break
            if data:
                try:
                    self.protocol.data_received(data)
                except Exception as exc:  # a driver bug: end as unplugged rather than die
                    error = exc
                    break
        self.alive = False
        self.protocol.connection_lost(error)
        self.protocol = None


class StreamProtocol(serial.threaded.Protocol):
    """Runs in a ReaderThread: passes its bytes and its end to the driver's two methods."""

    def __init__(self, on_bytes, on_lost):
        self._on_bytes = on_bytes
        self._on_lost = on_lost

    def data_received(self, data):
        self._on_bytes(data)

    def connection_lost(self, exc):
        self._on_lost(exc)


class Delivery:
    """Hands samples from a reader thread to the user: to `callback` if given, else to a
    bounded queue that `iterate()` reads. A full queue drops its oldest sample (counted in
    `dropped`); a callback that raises is counted in `callback_errors` and keeps its last
    exception in `last_callback_error`, so that the reader thread never dies of it."""

    def __init__(self, callback=None, queue_size=4096):
        self.callback = callback
        self.dropped = 0
        self.callback_errors = 0
        self.last_callback_error = None
        self._queue = queue.Queue(maxsize=queue_size)

    def put(self, sample):
        if self.callback is not None:
            try:
                self.callback(sample)
            except Exception as exc:  # the user's code: recorded, not allowed to stop reading
                self.callback_errors += 1
                self.last_callback_error = exc
            return
        while True:
            try:
                self._queue.put_nowait(sample)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                    self.dropped += 1
                except queue.Empty:
                    pass

    def iterate(self, stopped, timeout=None):
        """Yield queued samples; end once the queue is empty and `stopped()` is true, or
        after `timeout` s without a sample."""
        while True:
            try:
                yield self._queue.get(timeout=0.1 if timeout is None else timeout)
            except queue.Empty:
                if timeout is not None or stopped():
                    return
