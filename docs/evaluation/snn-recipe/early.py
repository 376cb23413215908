"""The tenth round (docs/evaluation/snn-recipe/README.md): how soon after contact the SNN's
decision from its spike counts so far is right and stays right, for forms of the loss that
weigh early output spikes. It trains the demo's model (the object task, the package's recipe,
12 epochs) on one set of grasps and scores it on grasps of fresh placements, each cut as the
live segmenter cuts it (live/segmenter.py on the fingertips' summed force: 1 s before the
onset to the detected release), as `neurohand demo` decides live.

    python docs/evaluation/snn-recipe/early.py --loss tw4 --seed 0 \\
        --train TRAIN_TENSOR --test FOLDER TENSOR

--loss: "tw<a>" the package's SpikeRate with early_weight a (w = 1 + a (1 - t/T); tw0 is
lava-dl's plain loss), "tq<a>" the same with a quadratic fall (w = 1 + a (1 - t/T)^2),
"prefix<k>" the mean of the plain loss over the k prefixes of the window ending at j T / k,
"mix<k>" half the plain loss on the whole window and half the mean over its k - 1 shorter
prefixes, "tt<a>" the weighting on the true class's rate only (the false classes' plain),
"tc<a>" the weighting on every rate but the false classes penalised only above their target.
--settings: JSON, network settings over the recipe's (e.g. '{"input_centre": false}').
--model FILE in place of --train scores a trained model file (the demo's model.pt).

Prints one RESULT line: the validation accuracy, the accuracy of the final decision
on the cut windows, the median time from contact (the segmenter's onset) to a right, stable
decision over the trials decided right, the share of trials stable within 1.5 s, the share
right 0.5 / 1 / 1.5 / 2 s after contact, and the output spikes per bin from the window's
start (the true class's neuron, the mean of the others).
"""

import argparse
import json

import numpy as np
import torch

from neurohand.live.segmenter import Segmenter
from neurohand.live.timeline import time_to_stable, timeline
from neurohand.snn import SpikeRate
from neurohand.snn.loss import spike_rate
from neurohand.training import modelfile, networks
from neurohand.training.data import Source
from neurohand.training.estimator import Classifier

RAW_HZ = 350.0  # the fingertips' sample rate in the simulated datasets
FINGERTIPS = ("thumb", "index", "middle", "ring")


def prefix_loss(ends):
    """The plain SpikeRate averaged over the prefixes of the window ending at each fraction."""
    plain = SpikeRate()

    def loss(kind, output, labels, settings=None):
        steps = output.shape[-1]
        parts = [plain(output[..., : max(1, round(f * steps))], labels) for f in ends]
        return sum(parts) / len(parts)

    return loss


def quadratic_loss(a):
    def loss(kind, output, labels, settings=None):
        steps = output.shape[-1]
        w = 1 + a * (1 - torch.arange(steps, dtype=output.dtype) / steps) ** 2
        rate = (output * w).sum(-1) / w.sum()
        target = SpikeRate().target(labels, rate.shape[1]).to(rate)
        return torch.nn.functional.mse_loss(rate, target, reduction="sum")

    return loss


def split_weight_loss(a, one_sided):
    """SpikeRate with the early weighting 1 + a (1 - t/T) on the true class's rate only; the
    false classes' rates plain (one_sided False) or, weighted, penalised only above their
    target (one_sided True). Either way a false spike early is no cheaper than a late one."""
    rates = SpikeRate(early_weight=a)

    def loss(kind, output, labels, settings=None):
        weighted = spike_rate(output, a)
        target = rates.target(labels, output.shape[1]).to(weighted)
        true = torch.nn.functional.one_hot(labels, output.shape[1]).to(weighted)
        if one_sided:
            false = torch.relu(weighted - target) * (1 - true)
        else:
            false = (spike_rate(output) - target) * (1 - true)
        return (((weighted - target) * true) ** 2 + false**2).sum()

    return loss


def configure(name):
    """The settings for the Classifier and, for the forms the package lacks, the loss."""
    kind, value = name.rstrip("0123456789."), name.lstrip("abcdefghijklmnopqrstuvwxyz")
    if kind == "tw":
        return {"early_weight": float(value)}
    if kind in ("tt", "tc"):
        networks.loss = split_weight_loss(float(value), one_sided=kind == "tc")
    elif kind == "tq":
        networks.loss = quadratic_loss(float(value))
    elif kind == "prefix":
        networks.loss = prefix_loss([j / int(value) for j in range(1, int(value) + 1)])
    elif kind == "mix":
        shorter = prefix_loss([j / int(value) for j in range(1, int(value))])
        plain = SpikeRate()
        networks.loss = lambda kind, o, y, s=None: 0.5 * plain(o, y) + 0.5 * shorter(kind, o, y)
    else:
        raise SystemExit("unknown --loss %r" % name)
    return {"early_weight": 0.0}


def live_windows(folder):
    """Per trial of a dataset folder: (window start, onset, release) in s, or None."""
    raw = Source(folder).raw("object", "all")
    cols = [[raw.channels.index("%s.F%s" % (f, a)) for a in "xyz"] for f in FINGERTIPS]
    out = []
    for trial in raw.X:
        grip = sum(np.sqrt((trial[:, c] ** 2).sum(axis=1)) for c in cols)
        segmenter, window = Segmenter(), None
        for j, g in enumerate(grip):
            event = segmenter.update(j / RAW_HZ, float(g))
            if event and event[0] == "start" and window is None:
                window = [max(0.0, event[1]), segmenter.onset_s, len(grip) / RAW_HZ]
            elif event and event[0] == "end" and window is not None:
                window[2] = event[1]
                break
        out.append(window)
    return out


def score(clf, test, windows, bin_s):
    """(final decisions right, times to a stable decision, output spikes per bin from each
    window's start: the true class's neuron and the mean of the others, right at 0.5 / 1 /
    1.5 / 2 s after contact)."""
    right, stable, profile, n = 0, [], np.zeros((80, 2)), np.zeros(80)
    right_at = {dt: [] for dt in (0.5, 1.0, 1.5, 2.0)}
    for counts, label, window in zip(test.X, test.y, windows):
        if window is None:  # the segmenter saw no grasp: a miss
            stable.append(None)
            continue
        start, onset, release = window
        b0, b1 = int(np.floor(start / bin_s)), int(np.ceil(release / bin_s))
        x = counts[:, b0:b1].astype(np.float32)
        line = timeline(clf, x, start, bin_s * 1000.0)
        right += int(line.decision[-1] == label)
        stable.append(time_to_stable(line, label, onset))
        for dt, hits in right_at.items():
            k = np.searchsorted(line.t_s, onset + dt)
            if k < len(line.decision):
                hits.append(line.decision[k] == label)
        with torch.no_grad():
            out = clf.network_(torch.from_numpy(x)[None])[0].numpy()[:, :80]
        others = (out.sum(axis=0) - out[label]) / (out.shape[0] - 1)
        profile[: out.shape[1]] += np.stack([out[label], others], axis=1)
        n[: out.shape[1]] += 1
    profile = profile / np.maximum(n, 1)[:, None]
    return right, stable, profile, {dt: float(np.mean(h)) for dt, h in right_at.items()}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--loss", default="tw4")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--settings", default="{}", help="JSON: more network settings to override")
    p.add_argument("--train", help="spike tensor of the training grasps")
    p.add_argument("--model", help="score this model file instead of training one")
    p.add_argument("--test", nargs=2, required=True, metavar=("FOLDER", "TENSOR"))
    args = p.parse_args()
    if (args.train is None) == (args.model is None):
        raise SystemExit("give --train or --model")
    torch.set_num_threads(1)
    settings = {**configure(args.loss), **json.loads(args.settings)}
    test = Source(args.test[1]).spikes("object", "all")
    if args.model:
        clf, classes, result = modelfile.load(args.model)[1], None, {"model": args.model}
    else:
        train = Source(args.train).spikes("object", "all")
        clf, classes = Classifier("snn", epochs=12, seed=args.seed, patience=12,
                                  settings=settings), train.classes  # fmt: skip
        clf.fit(train.X, train.y, n_classes=len(train.classes))
        result = {"loss": args.loss, "seed": args.seed, "settings": settings,
                  "val": max(h["val_accuracy"] for h in clf.history_)}  # fmt: skip
    if classes is not None and test.classes != classes:
        raise SystemExit("the two sets name different classes")
    bin_s = float(test.spec["bin_ms"]) / 1000.0
    right, stable, profile, right_at = score(clf, test, live_windows(args.test[0]), bin_s)
    decided = [t for t in stable if t is not None]
    result.update({
        "accuracy": right / len(test.y),
        "median_time_to_stable_s": float(np.median(decided)) if decided else None,
        "stable_within_1_5_s": float(np.mean([t is not None and t <= 1.5 for t in stable])),
        "right_after_contact_s": right_at,
        "output_per_bin_true_others": [[round(a, 3), round(b, 3)] for a, b in profile],
    })  # fmt: skip
    print("RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()
