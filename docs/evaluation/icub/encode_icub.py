"""The iCub grasp recordings (Soh, Su and Demiris, IROS 2012; ../shared/data/icub_grasp, its
README kept beside the data) as a spike tensor made with this package's receptor models: a
real-data check of the spiking classifier against the baselines on the same spikes.

    neurohand import icub ../shared/data/icub_grasp --out icub/
    python docs/evaluation/icub/encode_icub.py icub/ icub-spikes.npz
    neurohand evaluate --data icub-spikes.npz --models snn,transformer,lstm --tasks object

The recordings give no units, so each channel's scale comes from its range over the whole
set. That uses no labels. It is a stop-gap until streams declare what they measure (the
issue on other hands' recordings).

    taxels (60)           capacitive: the reading falls under pressure. The pressure is
                          p = max(0, rest - x), rest being the channel's 95th percentile
    finger_tactile (5)    per-finger maxima, rising under pressure: p = max(0, x - rest),
                          rest being the 5th percentile
    both                  p_n = p / the 99th percentile of p (over the set, per channel)
                          SA neuron: I = 20 p_n mV/ms; RA neuron: I = 2 |dp_n/dt| (per s)
    joints (9)            spindle Ia and II afferents (the firmware's code,
                          encoders/spindle.py) of L = (angle - min) / (max - min) per joint

Samples hold until the next one (10 Hz, the importer's assumption), the Izhikevich neurons
step at 1 ms, and the spikes are counted in 20 ms bins.
"""

import sys

import numpy as np

from neurohand.dataset import open_dataset
from neurohand.dataset.spikes import SpikeTensor, save_spikes
from neurohand.encoders.izhikevich import RA, SA, simulate
from neurohand.encoders.spindle import encode_stretch

BIN_MS = 20.0
SA_GAIN, RA_GAIN = 20.0, 2.0  # mV/ms at the 99th percentile of pressure; per unit / s
PRESSURE = {"taxels": (95, -1), "finger_tactile": (5, +1)}  # rest percentile, sign


def _normalised_pressures(trials):
    """{stream: (rest, scale, sign)} per channel, from every sample of the set."""
    out = {}
    for name, (percentile, sign) in PRESSURE.items():
        values = np.concatenate([t.streams[name].values for t in trials])
        rest = np.percentile(values, percentile, axis=0)
        p = np.maximum(0.0, sign * (values - rest))
        out[name] = (rest, np.maximum(np.percentile(p, 99, axis=0), 1e-6), sign)
    return out


def _joint_range(trials):
    values = np.concatenate([t.streams["joints"].values for t in trials])
    low, high = values.min(axis=0), values.max(axis=0)
    return low, np.maximum(high - low, 1e-6)


def _held(times_s, values, steps):
    """Sample-and-hold onto 1 ms steps: row k of the result is the last sample at or before
    k ms from the first sample."""
    k = np.searchsorted((times_s - times_s[0]) * 1000.0, np.arange(steps), side="right") - 1
    return values[np.maximum(k, 0)]


def _receptor_counts(trial, scales, steps, bins):
    """(2 channels, bins): SA then RA counts of every pressure channel of the trial."""
    counts = []
    for name, (rest, scale, sign) in scales.items():
        stream = trial.streams[name]
        p = np.maximum(0.0, sign * (stream.values - rest)) / scale
        rate = np.vstack([np.zeros((1, p.shape[1])), np.abs(np.diff(p, axis=0))
                          / np.maximum(np.diff(stream.t)[:, None], 1e-3)])  # fmt: skip
        for params, current in ((SA, SA_GAIN * p), (RA, RA_GAIN * rate)):
            step, neuron = simulate(_held(stream.t, current, steps), params)
            counts.append(_binned(step, neuron, current.shape[1], bins))
    return np.concatenate(counts)


def _binned(step, neuron, n, bins):
    out = np.zeros((n, bins), dtype=np.int64)
    np.add.at(out, (neuron, np.minimum(step // int(BIN_MS), bins - 1)), 1)
    return out


def _spindle_counts(trial, joint_range, bins):
    stream = trial.streams["joints"]
    low, span = joint_range
    neuron, time_s = encode_stretch(stream.t, np.clip((stream.values - low) / span, 0, 1))
    step = ((time_s - stream.t[0]) * 1000.0).astype(np.int64)
    return _binned(step, neuron, 2 * stream.values.shape[1], bins)


def _channel_names(trial):
    names, groups = [], []
    for name in PRESSURE:
        n = trial.streams[name].values.shape[1]
        for kind in ("SA", "RA"):
            names += ["%s%d.%s" % (name, i, kind) for i in range(n)]
            groups += [name] * n
    n = trial.streams["joints"].values.shape[1]
    names += ["joint%d.%s" % (i, kind) for i in range(n) for kind in ("Ia", "II")]
    return names, groups + ["proprio"] * (2 * n)


def main(folder, out):
    dataset = open_dataset(folder)
    trials = [dataset.load(i) for i in range(len(dataset))]
    scales, joint_range = _normalised_pressures(trials), _joint_range(trials)
    durations = [t.streams["taxels"].t[-1] - t.streams["taxels"].t[0] + 0.1 for t in trials]
    bins = int(np.ceil(max(durations) * 1000.0 / BIN_MS))
    spikes = np.zeros((len(trials), len(_channel_names(trials[0])[0]), bins), dtype=np.uint8)
    lengths = np.zeros(len(trials), dtype=np.int64)
    for i, (trial, duration) in enumerate(zip(trials, durations)):
        steps = int(round(duration * 1000.0))
        lengths[i] = int(np.ceil(steps / BIN_MS))
        counts = np.concatenate([_receptor_counts(trial, scales, steps, lengths[i]),
                                 _spindle_counts(trial, joint_range, lengths[i])])  # fmt: skip
        spikes[i, :, : lengths[i]] = np.minimum(counts, 255)
    names = dataset.label_sets["object"]
    labels = np.array([names.index(e["labels"]["object"]) for e in dataset.entries])
    channels, groups = _channel_names(trials[0])
    tensor = SpikeTensor(
        spikes,
        lengths,
        BIN_MS,
        channels,
        groups,
        {"object": names},
        {"object": labels},
        {"source": "iCub grasp dataset, encode_icub.py"},
    )
    save_spikes(out, tensor)
    print("wrote %s: %d trials, %d channels, %d bins, %d spikes"
          % (out, len(trials), len(channels), bins, int(spikes.sum())))  # fmt: skip


if __name__ == "__main__":
    main(*sys.argv[1:3])
