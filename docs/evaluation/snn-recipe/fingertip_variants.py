"""The twelfth round (docs/evaluation/snn-recipe/README.md): a dataset folder encoded as
`neurohand encode --bin-ms 40` does (the package's spindle draws), with the fingertips'
receptors changed. An experiment, not a supported encoder: it swaps encoders.trial's
functions for the run.

    python docs/evaluation/snn-recipe/fingertip_variants.py gain 3 grasps/ OUT.npz
    python docs/evaluation/snn-recipe/fingertip_variants.py population 1,2,4 grasps/ OUT.npz

    gain S        the fingertip SA neurons' gain times S (`Gains.sa_fingertip_per_n`, 5 per N;
                  the bias current kept)
    population S  a population of receptor pairs per fingertip axis in place of one: the
                  fingertip channels replicated, the force scaled by each of the scales S (so
                  SA 5 x s per N and RA 0.1 x s per N/s, the bias kept: an SA threshold of
                  0.04 / s N)
"""

import sys

import numpy as np

from neurohand.dataset.manifest import open_dataset
from neurohand.dataset.spikes import save_spikes
from neurohand.encoders import batch, hand
from neurohand.encoders import spindle as spindle_encoding
from neurohand.encoders import trial as trial_encoding
from neurohand.encoders.currents import DEFAULT_GAINS, Gains
from neurohand.encoders.hand import encode_trial
from neurohand.layout import FINGERTIPS, Layout


def population_encoding(scales):
    layout = Layout(fingertips=tuple("%s%d" % (f, k) for f in FINGERTIPS
                                     for k in range(len(scales))))  # fmt: skip

    def trial_spikes(trial, layout_=None, seed=0):
        streams = trial_encoding.hand_streams(trial, Layout())
        if "fingertip" in streams:
            t, v = streams["fingertip"]
            columns = [v[:, 3 * f : 3 * f + 3] * s for f in range(len(FINGERTIPS)) for s in scales]
            streams["fingertip"] = (t, np.concatenate(columns, axis=1))
        spikes = encode_trial(streams, trial.duration_s, layout)
        t, lengths = trial_encoding.stretch_lengths(trial)
        ids, times = spindle_encoding.encode_stretch(t, lengths, seed=seed)
        return (np.concatenate([spikes.neuron.astype(np.int64), layout.n_neurons + ids]),
                np.concatenate([spikes.time_s, times]))  # fmt: skip

    def input_neurons(*args, **kwargs):
        names = layout.neuron_names()
        groups = [trial_encoding._host_group(layout, n) for n in layout.neurons]
        for i in range(trial_encoding.STRETCH_SENSORS):
            for afferent in ("Ia", "II"):
                names.append("stretch%d.%s" % (i, afferent))
                groups.append("proprio")
        return names, groups

    return trial_spikes, input_neurons


def use_sa_gain(scale):
    gains = Gains(sa_fingertip_per_n=DEFAULT_GAINS.sa_fingertip_per_n * scale)

    def encode_with_gains(streams, duration_s, layout=None, _gains=None, **options):
        return hand.encode_trial(streams, duration_s, layout, gains, **options)

    trial_encoding.encode_trial = encode_with_gains


def main(variant, scales, folder, out):
    if variant == "gain":
        use_sa_gain(scales[0])
    else:
        trial_encoding.trial_spikes, trial_encoding.input_neurons = population_encoding(scales)
    tensor = batch.encode_dataset(open_dataset(folder), bin_ms=40.0, workers=2)
    save_spikes(out, tensor)
    print(variant, scales, tensor.spikes.shape)


if __name__ == "__main__":
    if len(sys.argv) != 5 or sys.argv[1] not in ("gain", "population"):
        raise SystemExit(__doc__)
    main(sys.argv[1], [float(s) for s in sys.argv[2].split(",")], sys.argv[3], sys.argv[4])
