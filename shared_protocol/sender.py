"""Sending side: collect a window's spikes and turn them, and the other messages, into frames.

Used unchanged by the firmware (write = the UART's write) and by host-side tools and tests.
Everything is preallocated; in steady state add() and send_spikes() allocate nothing.
"""

from array import array

from . import frames, messages, spikes
from .compat import micropython, ptr8, ptr16
from .constants import ACK, HEADER_SIZE, HELLO, MAX_WINDOW_TICKS, RAW, SESSION, SPIKES, STATUS


@micropython.viper
def place_spike(counts_buf, positions_buf, train: int, window: int, offset: int) -> int:
    """Append tick `offset` to spike train `train`: counts[train] spikes at positions
    [train * window:], in time order. A spike in a tick that already has one (or earlier)
    is not placed: the protocol, like a refractory period, allows one spike per tick.
    Returns 1 when placed, 0 when merged. The caller keeps 0 <= offset < window."""
    counts = ptr16(counts_buf)
    positions = ptr8(positions_buf)
    n = int(counts[train])
    base = train * window
    if n and int(positions[base + n - 1]) >= offset:
        return 0
    positions[base + n] = offset
    counts[train] = n + 1
    return 1


class SpikeWindow:
    """The spikes of one window: neuron i's positions (ascending, one per tick at most) in
    positions[i * window : i * window + counts[i]]. counts (an array("H")) and positions (a
    bytearray) are its own, or views into a larger store (the firmware's window ring)."""

    def __init__(self, n_neurons, window, counts=None, positions=None):
        if not 0 < window <= MAX_WINDOW_TICKS:
            raise ValueError("window must be 1..%d ticks" % MAX_WINDOW_TICKS)
        self.n_neurons = n_neurons
        self.window = window
        # counts go up to window, which may be 256; offsets stay below it
        self.counts = array("H", [0] * n_neurons) if counts is None else counts
        self.positions = bytearray(n_neurons * window) if positions is None else positions
        self.merged = 0  # spikes dropped because their neuron had already spiked in that tick

    @micropython.viper
    def clear(self):
        counts = ptr16(self.counts)
        for i in range(int(self.n_neurons)):
            counts[i] = 0

    def add(self, neuron, offset):
        """Record a spike of `neuron` at tick `offset` of the window, in time order; False
        (counted in merged) when the neuron already spiked in that tick (place_spike)."""
        if not 0 <= neuron < self.n_neurons or not 0 <= offset < self.window:
            raise ValueError("spike outside the window")
        if place_spike(self.counts, self.positions, neuron, self.window, offset):
            return True
        self.merged += 1
        return False

    def total(self):
        total = 0
        for i in range(self.n_neurons):
            total += self.counts[i]
        return total


class FrameSender:
    """Builds frames with consecutive sequence numbers and hands each to write(buf, n), the
    MicroPython stream signature (the first n bytes of buf are the frame). A write that
    returns fewer than n bytes counts as an overflow: the receiver sees that frame lost."""

    def __init__(self, write):
        self.write = write
        self.body = frames.new_body()
        self.wire = frames.new_wire()
        self.seq = 0
        self.frames_sent = 0
        self.overflows = 0  # frames the port did not take whole
        self.layout = 0  # layout CRC of the last HELLO sent, which SESSION frames name
        self._group_for_window = 0
        self._group = 0

    @micropython.native
    def _send(self, frame_type, payload_end):
        n = frames.finish_into(
            self.body, payload_end - HEADER_SIZE, frame_type, self.seq, self.wire
        )
        self.seq = (self.seq + 1) & 0xFF
        self.frames_sent += 1
        written = self.write(self.wire, n)
        if written is not None and written < n:
            self.overflows += 1
        return n

    @micropython.viper
    def send_spikes(self, t0: int, window) -> int:
        """Send window (a SpikeWindow) as SPIKES frames for the window starting at tick t0:
        one frame, or several covering consecutive neuron ranges when one cannot hold the
        worst case. Returns the bytes written."""
        ticks = int(window.window)
        if int(self._group_for_window) != ticks:
            self._group = spikes.max_neurons_per_frame(ticks)
            self._group_for_window = ticks
        group = int(self._group)
        n = int(window.n_neurons)
        counts = window.counts
        positions = window.positions
        body = self.body
        header = int(HEADER_SIZE)  # imported names are objects in viper code
        sent = 0
        first = 0
        while True:
            count = n - first
            if count > group:
                count = group
            # spikes.encode_into's work, called directly (it only fills in defaults)
            whole = 1 if count == n else 0
            end = spikes._encode(
                body, header, t0, counts, positions, ticks, ticks, first, count, whole
            )
            sent += int(self._send(SPIKES, end))
            first += count
            if first >= n:
                return sent

    def send_hello(self, hello):
        end = messages.pack_hello(hello, self.body, HEADER_SIZE)
        self.layout = messages.layout_crc(self.body, HEADER_SIZE, end)
        return self._send(HELLO, end)

    def send_session(self, session):
        """A SESSION frame of `session` (messages.Session), naming the layout of the last
        HELLO sent whatever session.layout holds."""
        session.layout = self.layout
        return self._send(SESSION, messages.pack_session(session, self.body, HEADER_SIZE))

    def send_status(self, status):
        return self._send(STATUS, messages.pack_status(status, self.body, HEADER_SIZE))

    def send_ack(self, ack):
        return self._send(ACK, messages.pack_ack(ack, self.body, HEADER_SIZE))

    def send_raw(self, t0, dts, values, n_channels):
        return self._send(
            RAW, messages.pack_raw(self.body, HEADER_SIZE, t0, dts, values, n_channels)
        )
