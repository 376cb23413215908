"""The eleventh round (docs/evaluation/snn-recipe/README.md): the SNN on one of Table I's
splits, with each part of the inputs (fingertip, skin, proprioception) given as the receptor
spikes, as those spikes' counts standardised and split ON/OFF (`spikes-z`), as the receptor
neurons' input currents (`currents`, explore.py's), or as the raw channels ON/OFF (`analog`,
explore.py's; `analog-abs` their magnitudes, `analog-abs-on` only the ON half of those,
twelfth round); `spikes-sa` keeps the SA neurons' spikes alone and `"bias": 1` adds an
input that is 1 in every bin (twelfth round). Prints one RESULT line: the test accuracy and
the validation curve.

    python docs/evaluation/snn-recipe/parts.py '{"tensor": "grasps-40ms.npz",
        "folder": "grasps/", "task": "object-pose", "repeat": 0, "proprio": "spikes-z"}'

`tensor` is `neurohand encode --bin-ms 40`'s (or encoder_variants.py's) spike tensor of the
dataset `folder` (needed for `analog` and `currents`). The split is the evaluation's
(training.evaluate.split(y, 0.7, repeat)); the estimator holds out its 15 % validation part
of the training side, trains 12 epochs and keeps the best validation epoch. The ON/OFF
statistics come from the training side only. `currents` reads a `currents.npy` beside the
tensor: explore.current_inputs of the whole tensor, made once.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from neurohand.training import estimator
from neurohand.training.data import Source
from neurohand.training.evaluate import split

PER_BIN = 14  # samples of the 350 Hz raw grid in a 40 ms bin
PARTS = ("fingertip", "skin", "proprio")
KINDS = ("spikes", "spikes-z", "spikes-sa", "currents", "analog", "analog-abs", "analog-abs-on")


def part_of(channel):
    if channel.startswith("stretch") or channel.endswith((".angle", ".stretch")):
        return "proprio"
    return "skin" if channel.startswith("cell") else "fingertip"


def on_off(X, train):
    """X (trials, channels, bins) standardised per channel on the training trials, as
    relu(z) and relu(-z): two inputs per channel."""
    mean = X[train].mean(axis=(0, 2), keepdims=True)
    std = np.maximum(X[train].std(axis=(0, 2), keepdims=True), 1e-6)
    z = (X - mean) / std
    return np.concatenate([np.maximum(z, 0), np.maximum(-z, 0)], axis=1)


def inputs(cfg, spikes, train):
    kinds = {part: cfg.pop(part, "spikes") for part in PARTS}
    if any(k not in KINDS for k in kinds.values()):
        raise SystemExit("each part is one of %s" % ", ".join(KINDS))
    bins = spikes.X.shape[2]
    if any(k.startswith("analog") for k in kinds.values()):
        raw = Source(cfg["folder"]).raw(cfg.get("task", "object"), "all")
        bins = min(bins, raw.X.shape[1] // PER_BIN)
        grid = raw.X[:, : bins * PER_BIN]
        binned = grid.reshape(len(grid), bins, PER_BIN, -1).mean(axis=2).transpose(0, 2, 1)
    out = []
    for part, kind in kinds.items():
        if kind.startswith("analog"):
            cols = [j for j, c in enumerate(raw.channels) if part_of(c) == part]
            A = binned[:, cols]
            Z = on_off(np.abs(A) if kind.startswith("analog-abs") else A, train)
            out.append(Z[:, : len(cols)] if kind.endswith("-on") else Z)
            continue
        rows = [k for k, c in enumerate(spikes.channels) if part_of(c) == part]
        if kind == "spikes-sa":  # the SA neurons' spikes alone
            rows = [k for k in rows if spikes.channels[k].endswith(".SA")]
        source = spikes.X
        if kind == "currents":
            source = np.load(Path(cfg["tensor"]).with_name("currents.npy"), mmap_mode="r")
        X = np.asarray(source[:, rows, :bins], dtype=np.float32)
        out.append(on_off(X, train) if kind == "spikes-z" else X)
    if cfg.get("bias"):  # a constant input: a learnable bias of each first-layer neuron
        out.append(np.ones((len(spikes.y), 1, bins), dtype=np.float32))
    return np.concatenate(out, axis=1).astype(np.float32), kinds


def main(cfg):
    torch.set_num_threads(1)
    task, repeat = cfg.get("task", "object"), cfg.get("repeat", 0)
    spikes = Source(cfg["tensor"]).spikes(task, "all")
    y = spikes.y
    train, test = split(y, 0.7, repeat)
    X, kinds = inputs(cfg, spikes, train)
    classifier = estimator.Classifier("snn", epochs=12, patience=100, seed=cfg.get("seed", 0))
    start = time.time()
    classifier.fit(X[train], y[train], n_classes=len(spikes.classes))
    result = {
        "tensor": cfg["tensor"], "task": task, "repeat": repeat, **kinds,
        "bias": cfg.get("bias", 0),
        "test": round(classifier.score(X[test], y[test]), 4),
        "val": [round(h["val_accuracy"], 3) for h in classifier.history_],
        "seconds": round(time.time() - start),
    }  # fmt: skip
    print("RESULT", json.dumps(result), flush=True)


if __name__ == "__main__":
    main(json.loads(sys.argv[1]))
