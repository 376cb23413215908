"""The open SPIKES windows: spikes of a sample interval land in the window of their tick,
and a window is sent once time has passed its end.

The ring keeps every window's spike trains in two flat arrays, so that placing a spike is
pointer arithmetic (no per-window objects); the SpikeWindow of each slot is a view into
them, for sending.
"""

import struct
from array import array

import micropython
from micropython import const

from shared_protocol.compat import ptr8, ptr16, ptr32
from shared_protocol.sender import SpikeWindow

_FIRST = const(0)  # index of the oldest open window (window k starts at k * window_ticks)
_WINDOW = const(1)  # ticks per window
_DEPTH = const(2)  # windows in the ring
_NEURONS = const(3)
_SPIKES = const(4)  # spikes placed
_DROPPED = const(5)  # spikes merged into a neuron's spike in the same tick, or off the ring


class WindowRing:
    def __init__(self, n_neurons, window_ticks, depth, sender, spike_log=None):
        self.window_ticks = window_ticks
        self.depth = depth
        self._state = array("i", [0, window_ticks, depth, n_neurons, 0, 0])
        self.next_close = window_ticks  # where the oldest open window (window 0) ends
        self._counts = array("H", [0] * (depth * n_neurons))
        self._positions = bytearray(depth * n_neurons * window_ticks)
        counts = memoryview(self._counts)
        positions = memoryview(self._positions)
        per_window = n_neurons * window_ticks
        self.windows = [
            SpikeWindow(
                n_neurons,
                window_ticks,
                counts[k * n_neurons : (k + 1) * n_neurons],
                positions[k * per_window : (k + 1) * per_window],
            )
            for k in range(depth)
        ]
        self.sender = sender
        self.spike_log = spike_log  # gets (u32 tick, u16 neuron) per spike sent, or None
        self._record = bytearray(6)

    @property
    def first(self):
        return self._state[_FIRST]

    @property
    def spikes(self):
        return self._state[_SPIKES]

    @property
    def dropped(self):
        return self._state[_DROPPED]

    def restart(self, tick):
        """Drop everything open and start with the window holding tick."""
        for window in self.windows:
            window.clear()
        self._state[_FIRST] = tick // self.window_ticks
        self.next_close = (self._state[_FIRST] + 1) * self.window_ticks

    @micropython.viper
    def add_spikes(self, neurons_buf, ticks_buf, n: int):
        """Place spikes neurons[i] at ticks[i], i < n (a bytearray and an array("i"), in time
        order per neuron: the spindle encoder's emit), each in the window of its tick."""
        state = ptr32(self._state)
        neurons = ptr8(neurons_buf)
        ticks = ptr32(ticks_buf)
        w = int(state[_WINDOW])
        depth = int(state[_DEPTH])
        first = int(state[_FIRST])
        n_neurons = int(state[_NEURONS])
        counts = ptr16(self._counts)
        positions = ptr8(self._positions)
        placed = 0
        for i in range(n):
            tick = int(ticks[i])
            k = tick // w
            if k - first >= depth or k < first:
                continue  # cannot happen with depth from the period; counted as dropped
            offset = tick - k * w
            train = (k % depth) * n_neurons + int(neurons[i])
            # sender.place_spike's rule, inline (a call per spike would cost more): one
            # spike per tick, appended in time order
            count = int(counts[train])
            at = train * w
            if count and int(positions[at + count - 1]) >= offset:
                continue  # merged into the spike in that tick: counted as dropped
            positions[at + count] = offset
            counts[train] = count + 1
            placed += 1
        state[_SPIKES] = int(state[_SPIKES]) + placed
        state[_DROPPED] = int(state[_DROPPED]) + n - placed

    @micropython.viper
    def flush_before(self, tick: int):
        """Send every window that ends at or before tick; next_close becomes the tick at
        which the oldest open window ends (a caller may skip the call until then)."""
        state = ptr32(self._state)
        w = int(state[_WINDOW])
        while (int(state[_FIRST]) + 1) * w <= tick:
            first = int(state[_FIRST])
            window = self.windows[first % int(state[_DEPTH])]
            if self.spike_log:  # a file, or None
                self._log(first * w, window)  # before sending: a reset may cut in
            self.sender.send_spikes(first * w, window)
            window.clear()
            state[_FIRST] = first + 1
        self.next_close = (int(state[_FIRST]) + 1) * w

    def _log(self, t0, window):
        record = self._record
        for neuron in range(window.n_neurons):
            base = neuron * window.window
            for j in range(window.counts[neuron]):
                struct.pack_into("<IH", record, 0, t0 + window.positions[base + j], neuron)
                self.spike_log.write(record)
