"""Event-based tactile recordings from elsewhere -> the spike-tensor format (spikes.py).

An event sensor (a neuromorphic tactile skin, an event camera watching a gel) gives, per
recording, a list of events: which taxel, which polarity (on: pressure rising, off:
falling), when. Each (taxel, polarity) pair becomes one input channel of the SNN:

    channel = 2 taxel + (1 if polarity > 0 else 0)     named "<taxel name>.off" / ".on"

and its events are counted in bins of bin_ms from the recording's start (its first event,
or t0_s), as encoders/trial.py bins the receptors' spikes. Two readers:

    from_events(taxel, polarity, time_s)   plain arrays, times in seconds
    from_tonic(events, sensor_size)        the `tonic` library's structured event arrays
                                           (fields x, y for 2-D sensors, p, t in
                                           microseconds), read as arrays: tonic itself is not
                                           needed, nor reimplemented; its transforms (denoise,
                                           crop, ...) can run before this

    tensor = spike_tensor(recordings, labels, label_names, taxel_names, bin_ms=20.0)
    save_spikes("events.npz", tensor)        # then train / evaluate / test read it

Counts above 255 in one bin are clipped, as everywhere in the format.
"""

import numpy as np

from .spikes import SpikeTensor, bin_index, bin_spikes
from .trial import DatasetError


def from_events(taxel, polarity, time_s, t0_s=None):
    """(channel, time from the recording's start in s) of events given as arrays."""
    taxel = np.asarray(taxel, dtype=np.int64)
    polarity = np.asarray(polarity)
    time_s = np.asarray(time_s, dtype=np.float64)
    if not taxel.shape == polarity.shape == time_s.shape or taxel.ndim != 1:
        raise DatasetError("taxel, polarity and time must be 1-D arrays of one length")
    if (taxel < 0).any():
        raise DatasetError("taxel indices must be >= 0")
    start = (time_s.min() if len(time_s) else 0.0) if t0_s is None else t0_s
    return 2 * taxel + (polarity > 0), time_s - start


def from_tonic(events, sensor_size, t0_s=None):
    """(channel, time in s) of a tonic event array: taxel = x (+ y * width for a 2-D
    sensor), polarity p, time t in microseconds. sensor_size is tonic's (width, height,
    polarities)."""
    names = getattr(getattr(events, "dtype", None), "names", None) or ()
    if not {"x", "p", "t"} <= set(names):
        raise DatasetError("not a tonic event array: it needs fields x, p and t (has %s)"
                           % (", ".join(names) or "none"))  # fmt: skip
    taxel = events["x"].astype(np.int64)
    if "y" in names:
        taxel = taxel + events["y"].astype(np.int64) * int(sensor_size[0])
    return from_events(taxel, events["p"], events["t"].astype(np.float64) * 1e-6, t0_s)


def channel_names(taxel_names):
    """The channel names of taxels so named: "<name>.off", "<name>.on" for each."""
    return ["%s.%s" % (name, pol) for name in taxel_names for pol in ("off", "on")]


def spike_tensor(recordings, labels, label_names, taxel_names, bin_ms=20.0, kind="object",
                 group="events"):  # fmt: skip
    """A SpikeTensor of recordings [(channel, time_s), ...] (from_events / from_tonic), with
    one label index per recording into label_names (for label kind `kind`)."""
    if len(recordings) != len(labels):
        raise DatasetError("one label per recording: %d recordings, %d labels"
                           % (len(recordings), len(labels)))  # fmt: skip
    n_channels = 2 * len(taxel_names)
    lengths = []
    for channel, time_s in recordings:
        if len(channel) and int(np.max(channel)) >= n_channels:
            raise DatasetError("an event's taxel is beyond the %d taxels named" % len(taxel_names))
        last = bin_index(np.max(time_s), bin_ms) + 1 if len(time_s) else 0
        lengths.append(int(last))
    n_bins = max(lengths, default=0)
    spikes = np.zeros((len(recordings), n_channels, n_bins), dtype=np.uint8)
    for k, (channel, time_s) in enumerate(recordings):
        spikes[k, :, : lengths[k]] = bin_spikes(channel, time_s, n_channels, lengths[k], bin_ms)
    ids = np.asarray(labels, dtype=np.int64)
    if len(ids) and ((ids < -1) | (ids >= len(label_names))).any():
        raise DatasetError("labels must index label_names (or be -1)")
    return SpikeTensor(spikes, np.array(lengths, dtype=np.int64), float(bin_ms),
                       channel_names(taxel_names), [group] * n_channels,
                       {kind: list(label_names)}, {kind: ids},
                       {"source": "events (dataset/events.py)"})  # fmt: skip
