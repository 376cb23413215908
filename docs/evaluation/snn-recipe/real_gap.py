"""The sixteenth round's harness (README): why the SNN trails a Transformer on the iCub spikes
and not on the simulated hand's.

    python real_gap.py variant '{"name": "ws", "data": "icub-spikes.npz", "repeat": 0,
                                 "weight_scale": 0.5}'
        one explore.py run (its keys, and these):
        input "onoff"      each channel's counts standardised on the training part, z, and
                           split into relu(z), relu(-z) (give "input_gain": false with these
                           four); "on": relu(z) alone; "off": relu(-z) alone; "centred": z
        input "relay"      ON / OFF relay neurons: CUBA neurons (the paper's parameters)
                           driven by +relay_k z and -relay_k z, their spikes the inputs
        input "centre"     the counts of the channels "rows" (all if absent) minus their
                           training mean, the other channels as they are
        input "bias"       the counts and one more input of 1 in every bin
        input "smooth"     counts averaged over 16 bins and held: the Transformer's view
        rate_over "trial"  SpikeRate's rate over each trial's own length (its last active
                           input bin + 1 + "extra" bins), not over the padded window
        xi                 fluctuation-driven initialisation (Rossbroich, Gygax and Zenke
                           2022): each block's initial weights scaled, block by block on 256
                           training inputs, so that the RMS over its neurons of the free
                           membrane potential's standard deviation (no spikes, no reset) is
                           theta / xi
    python real_gap.py groups DATA REPEATS GROUP...
        the package's SNN and Transformer on each group of a spike tensor's channels,
        evaluation splits 0 .. REPEATS-1 (the seed of each run its repeat)
    python real_gap.py subsets DATA TASK WEIGHT_SCALE SUBSET_SEED
        the package's SNN, initial weights x WEIGHT_SCALE, on a stratified 202-trial subset
        of DATA (the thirteenth round's size), evaluation splits 0-4
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from sklearn.model_selection import train_test_split

sys.path.insert(0, str(Path(__file__).parent))
import explore  # noqa: E402

from neurohand.snn import PAPER, input_gains  # noqa: E402
from neurohand.snn.cuba import CubaNeuron  # noqa: E402
from neurohand.training import estimator  # noqa: E402
from neurohand.training.data import Source  # noqa: E402
from neurohand.training.evaluate import split  # noqa: E402


def standardised(X, train):
    mean = train.mean(axis=(0, 2), keepdims=True)
    return ((X - mean) / np.maximum(train.std(axis=(0, 2), keepdims=True), 1e-3)).astype(np.float32)


def onoff(X, train):
    z = standardised(X, train)
    return np.concatenate([np.maximum(z, 0), np.maximum(-z, 0)], axis=1)


def relays(X, train, k):
    z = torch.from_numpy(standardised(X, train))
    neuron = CubaNeuron(PAPER)
    with torch.no_grad():
        on, off = (torch.cat([neuron(sign * k * z[i : i + 64])[0] for i in range(0, len(z), 64)])
                   for sign in (1, -1))  # fmt: skip
    return np.concatenate([on.numpy(), off.numpy()], axis=1).astype(np.float32)


def centred_rows(X, train, rows):
    rows = list(range(X.shape[1])) if rows is None else rows
    X = X.copy()
    X[:, rows] -= train[:, rows].mean(axis=(0, 2), keepdims=True)
    return X


def with_bias(X, train):
    return np.concatenate([X, np.ones(X.shape[:1] + (1,) + X.shape[2:], np.float32)], axis=1)


def smooth(X, train, k=16):
    n, c, bins = X.shape
    padded = np.zeros((n, c, -(-bins // k) * k), np.float32)
    padded[..., :bins] = X
    return np.repeat(padded.reshape(n, c, -1, k).mean(-1), k, axis=-1)[..., :bins]


def free_voltage(z, params=PAPER):
    """The CUBA neuron's voltage for input z (batch, neurons, time) without spikes."""
    u = torch.zeros_like(z[..., 0])
    v = torch.zeros_like(u)
    out = []
    for t in range(z.shape[-1]):
        u = (1 - params.current_decay) * u + z[..., t]
        v = (1 - params.voltage_decay) * v + u
        out.append(v)
    return torch.stack(out, -1)


def variant(cfg):
    xi, rate_over, extra = cfg.pop("xi", None), cfg.pop("rate_over", "window"), cfg.pop("extra", 0)
    relay_k, rows = cfg.pop("relay_k", 0.3), cfg.pop("rows", None)
    explore.INPUT_TRANSFORMS.update(
        onoff=onoff, smooth=smooth, centred=standardised, bias=with_bias,
        on=lambda X, train: np.ascontiguousarray(onoff(X, train)[:, : X.shape[1]]),
        off=lambda X, train: np.ascontiguousarray(onoff(X, train)[:, X.shape[1] :]),
        relay=lambda X, train: relays(X, train, relay_k),
        centre=lambda X, train: centred_rows(X, train, rows),
    )  # fmt: skip
    build, state = explore.BUILD, {}
    if xi is not None:
        inputs = Source(cfg["data"]).spikes(cfg.get("task", "object"), "all", cfg.get("bin_ms"))
        train, _ = split(inputs.y, 0.7, cfg.get("repeat", 0))
        sample = torch.from_numpy(np.asarray(inputs.X[train][:256], dtype=np.float32))
        gains = input_gains(inputs.X[train], "std")

    def build_variant(kind, n_inputs, n_classes, settings):
        net = build(kind, n_inputs, n_classes, settings)
        if xi is not None:
            net.set_input_gain(gains)
            with torch.no_grad():
                x = sample
                for block in net.blocks:
                    sd = free_voltage(block.synapse(x)).std(dim=(0, 2))
                    block.synapse.linear.weight.mul_(PAPER.threshold / xi / sd.pow(2).mean().sqrt())
                    x = block(x)
        forward = net.forward

        def run(x):
            active = (x.sum(1) > 0).float() * torch.arange(1, x.shape[2] + 1)
            state["bins"] = (active.amax(dim=1) + extra).clamp(1, x.shape[2])
            return forward(x)

        net.forward = run
        return net

    explore.BUILD = build_variant
    if rate_over == "trial":

        def loss(self, kind, output, labels, settings=None):
            rate = output.sum(-1) / state["bins"][:, None]
            return F.mse_loss(rate, self.rate_loss.target(labels, rate.shape[1]).to(rate),
                              reduction="sum")  # fmt: skip

        explore.Variant.loss = loss
    explore.main(cfg)


def groups(data, repeats, names):
    torch.set_num_threads(2)
    source = Source(data)
    for sensors in names:
        means = {}
        for model in ("snn", "transformer"):
            inputs = source.inputs(model, "object", sensors)
            scores = []
            for r in range(repeats):
                train, test = split(inputs.y, 0.7, r)
                c = estimator.Classifier(model, seed=r)
                c.fit(inputs.X[train], inputs.y[train], n_classes=len(inputs.classes))
                scores.append(c.score(inputs.X[test], inputs.y[test]))
            means[model] = float(np.mean(scores))
        print(json.dumps({"sensors": sensors, **means}), flush=True)


def subsets(data, task, scale, subset_seed):
    torch.set_num_threads(1)
    inputs = Source(data).spikes(task, "all", None)
    index, _ = train_test_split(np.arange(len(inputs.y)), train_size=202,
                                random_state=subset_seed, stratify=inputs.y)  # fmt: skip
    X, y = inputs.X[index], inputs.y[index]
    for r in range(5):
        train, test = split(y, 0.7, r)
        c = estimator.Classifier("snn", seed=r, settings={"weight_scale": scale}).fit(
            X[train], y[train], n_classes=len(inputs.classes)
        )
        best_val = max(h["val_accuracy"] for h in c.history_)
        result = {"scale": scale, "subset": subset_seed, "repeat": r,
                  "test": c.score(X[test], y[test]), "best_val": best_val}  # fmt: skip
        print(json.dumps(result), flush=True)


if __name__ == "__main__":
    mode, args = sys.argv[1], sys.argv[2:]
    if mode == "variant":
        variant(json.loads(args[0]))
    elif mode == "groups":
        groups(args[0], int(args[1]), args[2:])
    elif mode == "subsets":
        subsets(args[0], args[1], float(args[2]), int(args[3]))
    else:
        raise SystemExit("mode: variant, groups or subsets")
