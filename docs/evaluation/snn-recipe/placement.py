"""The fifth and sixth rounds (docs/evaluation/snn-recipe/README.md): the SNN trained on one set of
grasps and scored on grasps of fresh placements, with touch (fingertips and skin) and
proprioception each given either as the receptor spikes or as the raw channels, ON/OFF
(explore.py's analog: each channel averaged over the 40 ms bin, standardised on the
training set, split into relu(z) and relu(-z)); `--proprio analog-stretch` gives the
stretch sensors' stretch channels only, without their angle. `spikes-z` gives a part's spike
counts in the analog's ON/OFF form, and `--centre PART ...` those parts' counts minus their
training mean (signed).

    python docs/evaluation/snn-recipe/placement.py --touch spikes --proprio analog --seed 0 \\
        --train TRAIN_FOLDER TRAIN_TENSOR --test FOLDER TENSOR [--test FOLDER TENSOR ...]

Each set is a dataset folder and its spike tensor (`neurohand encode --bin-ms 40`, or
encoder_variants.py's). The SNN is the package's default (12 epochs, its input gains);
prints one RESULT line with each test set's accuracy and their trial-weighted mean.
"""

import argparse
import json
import time

import numpy as np
import torch

from neurohand.training import estimator
from neurohand.training.data import Source

PER_BIN = 14  # samples of the 350 Hz raw grid in a 40 ms bin
PARTS = ("touch", "proprio")


def _is_proprio_spikes(name):
    return name.startswith("stretch")


def _is_proprio_raw(name):
    return name.endswith(".angle") or name.endswith(".stretch")


class Inputs:
    """One set's spikes and binned raw channels, on the same trials and bins."""

    def __init__(self, folder, tensor):
        self.spikes = Source(tensor).spikes("object", "all")
        raw = Source(folder).raw("object", "all")
        if not (self.spikes.y == raw.y).all():
            raise SystemExit("%s and %s hold different trials" % (folder, tensor))
        self.bins = min(self.spikes.X.shape[2], raw.X.shape[1] // PER_BIN)
        grid = raw.X[:, : self.bins * PER_BIN]
        self.binned = grid.reshape(len(grid), self.bins, PER_BIN, -1).mean(axis=2)
        self.raw_channels = raw.channels
        self.y = self.spikes.y

    def matrix(self, kinds, stats, centre=()):
        """(trials, inputs, bins): each part as kinds[part] says; stats keeps the training
        set's means and deviations of the analog parts."""
        out = []
        for part in PARTS:
            proprio = part == "proprio"
            if kinds[part].startswith("spikes"):
                rows = [k for k, c in enumerate(self.spikes.channels)
                        if _is_proprio_spikes(c) == proprio]  # fmt: skip
                counts = self.spikes.X[:, rows, : self.bins].astype(np.float32)
                if kinds[part] == "spikes":
                    if part in centre:  # minus the training set's mean count, signed
                        if part not in stats:
                            stats[part] = counts.mean(axis=(0, 2))[:, None]
                        counts = counts - stats[part]
                    out.append(counts)
                    continue
                X = counts.transpose(0, 2, 1)  # spikes-z: the counts, ON/OFF as the analog
            else:
                cols = [j for j, c in enumerate(self.raw_channels)
                        if _is_proprio_raw(c) == proprio]  # fmt: skip
                if kinds[part] == "analog-stretch":
                    cols = [j for j in cols if self.raw_channels[j].endswith(".stretch")]
                X = self.binned[:, :, cols]
            if part not in stats:
                stats[part] = (X.mean(axis=(0, 1)), np.maximum(X.std(axis=(0, 1)), 1e-6))
            mean, std = stats[part]
            z = ((X - mean) / std).transpose(0, 2, 1)
            out.append(np.concatenate([np.maximum(z, 0), np.maximum(-z, 0)], axis=1))
        return np.concatenate(out, axis=1).astype(np.float32)


def _fit_length(X, bins):
    if X.shape[2] >= bins:
        return X[:, :, :bins]
    return np.pad(X, ((0, 0), (0, 0), (0, bins - X.shape[2])))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train", nargs=2, required=True, metavar=("FOLDER", "TENSOR"))
    parser.add_argument("--test", nargs=2, action="append", required=True,
                        metavar=("FOLDER", "TENSOR"))  # fmt: skip
    parser.add_argument("--touch", choices=("spikes", "spikes-z", "analog"), default="spikes")
    parser.add_argument("--proprio", choices=("spikes", "spikes-z", "analog", "analog-stretch"),
                        default="spikes")  # fmt: skip
    parser.add_argument("--centre", nargs="*", choices=PARTS, default=(),
                        help="parts whose spike counts lose their training mean")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    kinds = {part: getattr(args, part) for part in PARTS}
    stats = {}
    train = Inputs(*args.train)
    X = train.matrix(kinds, stats, args.centre)
    clf = estimator.Classifier("snn", epochs=12, patience=100, seed=args.seed)
    start = time.time()
    clf.fit(X, train.y, n_classes=len(train.spikes.classes))
    scores, sizes = {}, {}
    for folder, tensor in args.test:
        test = Inputs(folder, tensor)
        scores[folder] = clf.score(
            _fit_length(test.matrix(kinds, stats, args.centre), X.shape[2]), test.y
        )
        sizes[folder] = len(test.y)
    mean = sum(scores[k] * sizes[k] for k in scores) / sum(sizes.values())
    result = {**kinds, "centre": args.centre, "seed": args.seed, "fresh": mean, **scores,
              "seconds": round(time.time() - start)}  # fmt: skip
    print("RESULT", json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
