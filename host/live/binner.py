"""Spikes from several sources -> the counts of the model's input channels per bin.

The model file names its input channels in order (training/data.py: "thumb.Fx.SA",
"cell3.acc0.RA", "stretch2.Ia", ...). Each source registers the names of its neurons once
(the host encoder's layout names, the spindle afferents of the ESP32's HELLO); a spike of a
neuron the model does not use is dropped. Bins are [t0 + k w, t0 + (k + 1) w) on the host
clock; `take(t)` returns the bins that end at or before t, once every source has delivered
up to t (the caller knows: the encoder ran to t, the receiver aligned the device's frames
to t). Spikes that arrive for a bin already taken are counted in `late_spikes`, not added.
"""

import numpy as np

from ..dataset.spikes import bin_index


class Binner:
    def __init__(self, channels, bin_ms, t0_s=0.0):
        self.channels = list(channels)
        self.bin_ms = float(bin_ms)
        self.t0_s = float(t0_s)
        self._channel_of = {name: k for k, name in enumerate(self.channels)}
        self._maps = {}
        self._pending = []  # (channel, bin) int64 arrays
        self.bins_taken = 0
        self.late_spikes = 0
        self.unused_spikes = 0

    def _bin_of(self, t):
        return bin_index(t, self.bin_ms, self.t0_s)

    def register(self, source, neuron_names):
        """Names of a source's neurons, indexed by its neuron ids."""
        self._maps[source] = np.array([self._channel_of.get(n, -1) for n in neuron_names],
                                      dtype=np.int64)  # fmt: skip

    def missing_channels(self):
        """Model channels no registered source provides."""
        provided = set()
        for m in self._maps.values():
            provided.update(int(c) for c in m if c >= 0)
        return [name for k, name in enumerate(self.channels) if k not in provided]

    def add(self, source, neuron, time_s):
        """Spikes of one source: its neuron ids and their host-clock times."""
        channel = self._maps[source][np.asarray(neuron, dtype=np.int64)]
        k = self._bin_of(np.asarray(time_s, dtype=np.float64))
        used = channel >= 0
        self.unused_spikes += int((~used).sum())
        late = used & (k < self.bins_taken)
        self.late_spikes += int(late.sum())
        keep = used & ~late
        self._pending.append((channel[keep], k[keep]))

    def take(self, t_s):
        """(channels, n) float32 counts of the bins that end at or before t_s, not yet taken."""
        end = int(self._bin_of(t_s))
        n = max(0, end - self.bins_taken)
        out = np.zeros((len(self.channels), n), dtype=np.float32)
        if not self._pending:
            self.bins_taken += n
            return out
        channel = np.concatenate([c for c, _ in self._pending])
        k = np.concatenate([b for _, b in self._pending])
        now = k < self.bins_taken + n
        np.add.at(out, (channel[now], k[now] - self.bins_taken), 1.0)
        self._pending = [(channel[~now], k[~now])] if (~now).any() else []
        self.bins_taken += n
        return out

    def restart(self, t0_s):
        """Bin 0 starts at t0_s from now on; pending spikes before it are dropped."""
        self.t0_s = float(t0_s)
        self.bins_taken = 0
        self._pending = []
