"""The twelfth round (docs/evaluation/snn-recipe/README.md): a dataset folder encoded as
`neurohand encode --bin-ms 40` does (the package's spindle draws), with the fingertip SA
neurons' gain scaled (`Gains.sa_fingertip_per_n`, 5 per N; the bias current kept). An
experiment, not a supported encoder: it swaps the gains of encoders.trial's call for the run.

    python docs/evaluation/snn-recipe/sa_gain.py SCALE grasps/ OUT.npz
"""

import sys

from neurohand.dataset.manifest import open_dataset
from neurohand.dataset.spikes import save_spikes
from neurohand.encoders import batch, hand
from neurohand.encoders import trial as trial_encoding
from neurohand.encoders.currents import DEFAULT_GAINS, Gains


def main(scale, folder, out):
    gains = Gains(sa_fingertip_per_n=DEFAULT_GAINS.sa_fingertip_per_n * scale)

    def encode_trial(streams, duration_s, layout=None, _gains=None, **options):
        return hand.encode_trial(streams, duration_s, layout, gains, **options)

    trial_encoding.encode_trial = encode_trial
    tensor = batch.encode_dataset(open_dataset(folder), bin_ms=40.0, workers=2)
    save_spikes(out, tensor)
    print(scale, tensor.spikes.shape)


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    main(float(sys.argv[1]), sys.argv[2], sys.argv[3])
