"""The exploration harness behind docs/evaluation/snn-recipe/README.md: one SNN training run
on one split, with a variant of the recipe, printing each epoch and a RESULT line.

    neurohand encode --data grasps/ --out grasps-40ms.npz --bin-ms 40
    python docs/evaluation/snn-recipe/explore.py '{"name": "R", "data": "grasps-40ms.npz"}'

The split is the evaluation's first (training.evaluate.split(y, 0.7, seed 0)); the estimator
holds out its 15 % validation part of the training side, and the variants were compared on
that validation accuracy. The package's defaults are the recipe (input gains, batch 8, cosine
schedule); the keys below change one thing each, on top of whatever the defaults are at the
commit that runs it:

    task, sensors, bin_ms, epochs, learning_rate, batch_size, seed     as the estimator's
                    (seed 0 unless given)
    input           "mean" | "clip1" | "log" | "std" | "adapt": a transform of the inputs
                    before fit ("adapt": minus a running mean, adapted() below)
                    ("mean": each channel divided by its mean count; the package's input
                    gains do this inside the network now)
    input_gain      the first block's input gain rule (snn.input_gains): "std" (the
                    default since the fourth round), "mean" (the rule before it), or false
    gain_ref        the input gains times gain_ref / (the mean over inputs of each input's
                    count standard deviation on the training part): every input's gain
                    c / s_i with the same c on every dataset, in place of the rule's
                    mean_k s_k / s_i, whose overall scale follows the data
    weight_scale    initial weights times this (the package's settings.weight_scale)
    weight_norm     torch weight_norm per neuron
    true_rate, false_rate   the SpikeRate targets;  early_weight: its weighting of early
                    spikes (the package's default);  loss: "rate" | "ce" (cross-entropy on
                    the output spike counts)
    reg_low, r_min  + reg_low B mean_i relu(r_min - r_i): a floor on each hidden neuron's rate
    dropout         on the hidden blocks' spikes;  aug_drop: each input spike deleted with
                    this probability;  aug_shift: each sample shifted by up to this many bins
    learn_bias      a learnable bias current per neuron in every block, from 0 (what
                    snnTorch's nn.Linear has by default; lava-dl's Dense has none)
    hidden_centre   the hidden blocks' synapses read their input spikes minus a running mean
                    of each (updated from every training batch with this momentum, used in
                    training and evaluation alike; the sixteenth round's input centring one
                    block on: mean-only batch normalisation, [weight-norm] in docs/references.md)
    learn_decays    learnable decays per block;  weight_decay: AdamW's;  lava: lava-dl's
                    integer neurons and 8-bit weights (training.networks.LAVA_DL_SETTINGS)
    delays          learnable axonal delays of the hidden blocks' outputs, at most this many
                    bins (lava-dl's slayer.axon.Delay: per neuron, fractional while training,
                    rounded when evaluating);  delay_init: their initial spread, U(0, this)
    ema             validate and keep an exponential moving average of the weights, updated
                    after every step with this decay (0.99: about the last 100 steps)
    analog          the baselines' raw channels instead of the receptor spikes: the 350 Hz
                    grid averaged over each bin, standardised per channel on the training
                    part, and split into an ON and an OFF input (relu(z), relu(-z)); the
                    input gains are off (they equalise spike counts). It asks how well the
                    paper's network does without the receptor encoding's losses.
    currents        with data a spike tensor and dataset its trials' folder: each touch
                    receptor's input current (what its Izhikevich neuron receives,
                    encoders/hand.py), held between samples and averaged over each bin, in
                    place of its spikes; the spindles' spikes stay. It asks whether the
                    spikes lose what the currents hold (the neurons' thresholds and rate
                    code) or the currents already lost it (gains, |x|, derivatives).
    raw_proprio     with currents: the spindles' rows too are replaced, by the stretch
                    sensors' raw angle and stretch (the baselines' channels) averaged over
                    each bin, so that only the touch receptors' currents differ from analog
"""

import json
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

from neurohand.snn import SpikeRate
from neurohand.training import estimator, networks
from neurohand.training.data import Source
from neurohand.training.evaluate import split

INPUT_TRANSFORMS = {
    "raw": lambda X, train: X,
    "mean": lambda X, train: (
        X / np.maximum(train.mean(axis=(0, 2), keepdims=True), 1e-3) * train.mean()
    ),
    "clip1": lambda X, train: np.minimum(X, 1),
    "log": lambda X, train: np.log1p(X),
    "std": lambda X, train: X / np.maximum(train.std(axis=(0, 2), keepdims=True), 1e-3),
    "adapt": lambda X, train: adapted(X),
}


def adapted(X, tau_bins=25.0):
    """Each count minus its channel's causal exponential moving average (time constant
    tau_bins, 1 s at 40 ms bins, starting from 0): a centre that follows the grasp, as an
    adapting synapse would, in place of one mean over whole trials."""
    a = 1.0 / tau_bins
    out, level = np.empty_like(X), np.zeros(X.shape[:2], X.dtype)
    for t in range(X.shape[2]):
        out[:, :, t] = X[:, :, t] - level
        level += a * (X[:, :, t] - level)
    return out


def shifted(x, most):
    """Each sample of x (batch, channels, bins) moved by a random whole number of bins."""
    out = torch.zeros_like(x)
    bins = x.shape[2]
    for i, k in enumerate(torch.randint(-most, most + 1, (x.shape[0],)).tolist()):
        if k >= 0:
            out[i, :, k:] = x[i, :, : bins - k]
        else:
            out[i, :, : bins + k] = x[i, :, -k:]
    return out


class Variant:
    """The changes a configuration asks for, applied to the estimator's network and loss."""

    def __init__(self, cfg):
        self.weight_norm = cfg.pop("weight_norm", False)
        self.learn_decays = cfg.pop("learn_decays", False)
        self.dropout = cfg.pop("dropout", 0.0)
        self.aug_drop = cfg.pop("aug_drop", 0.0)
        self.aug_shift = cfg.pop("aug_shift", 0)
        self.loss_kind = cfg.pop("loss", "rate")
        self.rate_loss = SpikeRate(
            cfg.pop("true_rate", 0.5), cfg.pop("false_rate", 0.1),
            early_weight=cfg.pop("early_weight", networks.DEFAULT_SETTINGS["snn"]["early_weight"]),
        )  # fmt: skip
        self.reg_low, self.r_min = cfg.pop("reg_low", 0.0), cfg.pop("r_min", 0.02)
        self.delays, self.delay_init = cfg.pop("delays", 0), cfg.pop("delay_init", 0.0)
        self.learn_bias = cfg.pop("learn_bias", False)
        self.hidden_centre = cfg.pop("hidden_centre", 0.0)
        self.hidden = []

    def build(self, kind, n_inputs, n_classes, settings):
        net = BUILD(kind, n_inputs, n_classes, settings)
        for block in net.blocks:
            if self.learn_decays:
                n = block.neuron
                n.alpha_u = torch.nn.Parameter(n.alpha_u.clone())
                n.alpha_v = torch.nn.Parameter(n.alpha_v.clone())
            if self.weight_norm:
                torch.nn.utils.parametrizations.weight_norm(block.synapse.linear, dim=0)
            if self.learn_bias:
                self._add_bias(block.synapse)
        for block in net.blocks[1:]:
            if self.hidden_centre:
                self._centre(block.synapse, self.hidden_centre)
        for block in net.blocks[:-1]:
            if self.delays:
                n = block.synapse.linear.weight.shape[0]
                # stored / DELAY_RATE, so Adam's steps of ~1e-3 move a delay by ~0.1 bin
                block.axon_delay = torch.nn.Parameter(torch.rand(n) * self.delay_init / DELAY_RATE)
                block.forward = self._delayed(block)
            if self.dropout:
                block.forward = self._dropped(block)
            if self.reg_low:
                block.register_forward_hook(self._keep_hidden)
        if self.aug_drop or self.aug_shift:
            net.forward = self._augmented(net, net.forward)
        return net

    def _delayed(self, block):
        forward, most = block.forward, float(self.delays)

        def run(x):
            s = forward(x)
            d = (block.axon_delay * DELAY_RATE).clamp(0.0, most)
            if not block.training:
                d = d.round()
            k = d.detach().floor()
            f = (d - k)[None, :, None]
            t = torch.arange(s.shape[2])[None, :] - k.long()[:, None]  # (neurons, time)

            def take(idx):
                g = torch.gather(s, 2, idx.clamp_min(0).expand(s.shape[0], -1, -1))
                return g * (idx >= 0)

            return (1 - f) * take(t[None]) + f * take(t[None] - 1)

        return run

    @staticmethod
    def _add_bias(synapse):
        """A learnable bias current per neuron, from 0, added to the synapse's output."""
        synapse.learnt_bias = torch.nn.Parameter(torch.zeros(synapse.linear.weight.shape[0]))
        forward = synapse.forward
        synapse.forward = lambda x: forward(x) + synapse.learnt_bias[None, :, None]

    @staticmethod
    def _centre(synapse, momentum):
        """Input spikes minus a running mean per input: z = W (s - mu), mu a buffer."""
        synapse.register_buffer("running_centre", None)
        forward = synapse.forward

        def run(x):
            if synapse.training or synapse.running_centre is None:
                mean = x.detach().mean(dim=(0, 2))
                if synapse.running_centre is None:
                    synapse.running_centre = mean
                else:
                    synapse.running_centre.mul_(1 - momentum).add_(mean, alpha=momentum)
            return forward(x - synapse.running_centre[None, :, None])

        synapse.forward = run

    def _dropped(self, block):
        forward = block.forward
        return lambda x: F.dropout(forward(x), self.dropout, block.training)

    def _augmented(self, net, forward):
        def run(x):
            if net.training and self.aug_drop:
                x = torch.binomial(x, torch.full_like(x, 1 - self.aug_drop))
            if net.training and self.aug_shift:
                x = shifted(x, self.aug_shift)
            return forward(x)

        return run

    def _keep_hidden(self, module, inputs, output):
        if module.training:
            self.hidden.append(output)

    def loss(self, kind, output, labels, settings=None):
        if self.loss_kind == "ce":
            return F.cross_entropy(output.sum(-1), labels, reduction="sum")
        total = self.rate_loss(output, labels)
        for s in self.hidden:
            total = (
                total + self.reg_low * len(labels) * torch.relu(self.r_min - s.mean((0, 2))).mean()
            )
        self.hidden.clear()
        return total


BUILD = networks.build
DELAY_RATE = 100.0


def use_weight_average(decay):
    """Patch the estimator so that validation, and the weights it keeps, are an exponential
    moving average of the weights; training steps still update the raw weights."""
    cls = estimator.Classifier
    epoch, accuracy = cls._epoch, cls._accuracy
    state = {}

    def averaged_epoch(self, X, y, optimizer, generator):
        params = [p for p in self.network_.parameters()]
        if "raw" in state:  # training goes on from the raw weights
            with torch.no_grad():
                for p, r in zip(params, state["raw"]):
                    p.copy_(r)
        else:
            state["avg"] = [p.detach().clone() for p in params]
        step = optimizer.step

        def step_and_average(*a, **k):
            out = step(*a, **k)
            with torch.no_grad():
                for p, m in zip(params, state["avg"]):
                    m.mul_(decay).add_(p.detach(), alpha=1 - decay)
            return out

        optimizer.step = step_and_average
        try:
            return epoch(self, X, y, optimizer, generator)
        finally:
            optimizer.step = step
            with torch.no_grad():  # validation (and the best copy) see the average
                state["raw"] = [p.detach().clone() for p in params]
                for p, m in zip(params, state["avg"]):
                    p.copy_(m)

    cls._epoch = averaged_epoch
    cls._accuracy = accuracy


def analog_inputs(raw, train, bin_ms, rate_hz=350.0):
    """(trials, 2 channels, bins) ON/OFF inputs of the raw grid (trials, samples, channels)
    averaged over bins of bin_ms, standardised on the training trials (see `analog`)."""
    per_bin = int(round(bin_ms * rate_hz / 1000.0))
    bins = raw.shape[1] // per_bin
    X = raw[:, : bins * per_bin].reshape(len(raw), bins, per_bin, -1).mean(axis=2)
    mean = X[train].mean(axis=(0, 1))
    std = np.maximum(X[train].std(axis=(0, 1)), 1e-6)
    z = ((X - mean) / std).transpose(0, 2, 1)
    return np.concatenate([np.maximum(z, 0), np.maximum(-z, 0)], axis=1).astype(np.float32)


def current_inputs(X, channels, folder, bin_ms):
    """X (trials, channels, bins) with each touch receptor's row replaced by its binned input
    current (see `currents`); the trials are the folder's, in its order."""
    from neurohand.dataset import open_dataset
    from neurohand.encoders.hand import HandEncoder
    from neurohand.encoders.trial import hand_streams

    dataset = open_dataset(folder)
    if len(dataset) != len(X):
        raise SystemExit("currents: the folder and the tensor hold different trials")
    encoder = HandEncoder()
    names = encoder.layout.neuron_names()
    rows = {name: k for k, name in enumerate(channels)}
    steps = X.shape[2] * int(bin_ms)
    grid = (np.arange(steps) + 0.5) / 1000.0  # the 1 ms steps' midpoints
    out = X.astype(np.float32).copy()
    for i in range(len(dataset)):
        trial = dataset.load(i)
        for name, (t, values) in hand_streams(trial, encoder.layout).items():
            src = encoder.sources[name]
            src.previous = None  # each trial's first sample starts its RA neurons afresh
            cur = src.currents(np.asarray(t, np.float64), np.asarray(values, np.float64))
            held = np.searchsorted(np.asarray(t), grid, side="right") - 1
            signal = np.where(held[:, None] >= 0, cur[np.maximum(held, 0)], 0.0)
            binned = signal.reshape(X.shape[2], int(bin_ms), -1).mean(axis=1)
            for j in range(src.n_neurons):
                row = rows.get(names[src.first_neuron + j])
                if row is not None:
                    out[i, row] = binned[:, j]
    return out


def main(cfg):
    name, task = cfg.pop("name"), cfg.pop("task", "object")
    source = Source(cfg.pop("data"))
    sensors, bin_ms = cfg.pop("sensors", "all"), cfg.pop("bin_ms", None)
    analog = cfg.pop("analog", False)
    inputs = source.raw(task, sensors) if analog else source.spikes(task, sensors, bin_ms)
    train, test = split(inputs.y, 0.7, cfg.pop("repeat", 0))
    if analog:
        X = analog_inputs(inputs.X, train, bin_ms or 40.0)
    else:
        X = INPUT_TRANSFORMS[cfg.pop("input", "raw")](inputs.X, inputs.X[train])
    if cfg.pop("currents", False):
        folder = cfg.pop("dataset")
        X = current_inputs(X, inputs.channels, folder, inputs.spec["bin_ms"])
        if cfg.pop("raw_proprio", False):
            raw = Source(folder).raw(task, "proprio").X  # (trials, 350 Hz samples, 10)
            per_bin = int(round(inputs.spec["bin_ms"] * 0.35))
            bins = min(X.shape[2], raw.shape[1] // per_bin)
            binned = raw[:, : bins * per_bin].reshape(len(raw), bins, per_bin, -1).mean(axis=2)
            rows = [k for k, name in enumerate(inputs.channels) if name.startswith("stretch")]
            X[:, rows, :bins] = np.maximum(binned.transpose(0, 2, 1), 0.0)
            X[:, rows, bins:] = 0.0
    torch.set_num_threads(cfg.pop("threads", 1))
    options = {"epochs": cfg.pop("epochs", 12), "patience": 100, "seed": cfg.pop("seed", 0)}
    for key in ("learning_rate", "batch_size"):
        if key in cfg:
            options[key] = cfg.pop(key)
    if cfg.pop("lava", False):
        options["settings"] = dict(networks.LAVA_DL_SETTINGS)
    if "input_gain" in cfg:
        options.setdefault("settings", {})["input_gain"] = cfg.pop("input_gain")
    if analog:
        options["settings"] = {"input_gain": False}
    if "weight_scale" in cfg:  # the package's setting (training.networks)
        options.setdefault("settings", {})["weight_scale"] = cfg.pop("weight_scale")
    weight_decay = cfg.pop("weight_decay", 0.0)
    if weight_decay:
        adamw = torch.optim.AdamW
        estimator.torch.optim.Adam = lambda p, lr: adamw(p, lr=lr, weight_decay=weight_decay)
    gain_ref = cfg.pop("gain_ref", None)
    if gain_ref is not None:
        rule_gains = estimator.input_gains

        def referenced(counts, rule):
            s = np.asarray(counts, dtype=np.float64).std(axis=(0, 2)).mean()
            return rule_gains(counts, rule) * float(gain_ref / s)

        estimator.input_gains = referenced
    ema = cfg.pop("ema", 0.0)
    if ema:
        use_weight_average(ema)
    variant = Variant(cfg)
    if cfg:
        raise SystemExit("unknown keys: %s" % ", ".join(cfg))
    networks.build, networks.loss = variant.build, variant.loss
    classifier = estimator.Classifier("snn", progress=lambda r: print(json.dumps(r)), **options)
    t0 = time.time()
    classifier.fit(X[train], inputs.y[train], n_classes=len(inputs.classes))
    history = classifier.history_
    result = {
        "name": name, "task": task, "test": classifier.score(X[test], inputs.y[test]),
        "best_epoch": classifier.best_epoch_, "val": [h["val_accuracy"] for h in history],
        "train": [h["train_accuracy"] for h in history], "seconds": time.time() - t0,
    }  # fmt: skip
    print("RESULT", json.dumps(result), flush=True)


if __name__ == "__main__":
    main(json.loads(sys.argv[1]))
