"""The three classifiers of the paper by name, built from plain settings (what a model file
stores), with the input layout each expects and its loss.

    snn           snn.SpikingClassifier, inputs (batch, channels, bins) spike counts;
                  loss snn.SpikeRate (true rate 0.5, false rate 0.1, the paper's; early
                  spikes weighted more where the setting early_weight is above 0); predicts
                  the output neuron with the most spikes. Settings: float neurons by
                  default; LAVA_DL_SETTINGS (fixed_point + quantize_weights) train lava-dl's
                  integer forward with its surrogate backward
    lstm          baselines.LSTMClassifier, inputs (batch, time, channels) standardised raw
                  values; cross-entropy
    transformer   baselines.TransformerClassifier, same inputs; cross-entropy
"""

import dataclasses

import torch
import torch.nn.functional as F

from ..baselines.models import LSTMClassifier, TransformerClassifier
from ..snn import GAIN_RULES, CubaParams, SpikeRate, SpikingClassifier
from .names import MODEL_KINDS  # noqa: F401 - re-exported

# Defaults of each kind's settings (constructor keywords besides n_inputs and n_classes).
# The baselines average windows of 16 raw steps (350 Hz -> 21.9 Hz) before the network: on
# 6.6 s trials that is 145 steps instead of 2321, which makes the five-repeat evaluation of
# both tables fit in an hour on two CPU cores (self-attention's cost grows with the square of
# the steps); grasping has little information above a few Hz. The Transformer trains without
# dropout: on a CPU, drawing the attention dropout masks took 60 % of its forward time, and
# early stopping on the validation split guards against over-fitting instead.
#
# The SNN's input_gain (snn/network.py input_gains, fitted on the training part; the rule's
# name, or false): without gains the ten spindle afferents, which fire all the time (about
# 4 spikes per 40 ms bin against 0.01-0.24 for the receptors of touch), dominate the first
# layer's drive; gains for an equal mean drive ("mean", batch 8) took object-pose validation
# from 0.55 to 0.87 in 12 epochs, and gains for an equal variation ("std") to 0.95
# (docs/evaluation/snn-recipe, first and fourth rounds). A model file's true is "mean".
#
# The SNN's early_weight (snn/loss.py: a spike at the window's start counts 1 + a times one at
# its end; 0 is lava-dl's SpikeRate, the default): for a model that decides live. With 4 its
# decisions from the spike counts so far were right and stable 0.4 s sooner after contact on
# grasps of fresh placements, at no cost there, but Table I's random splits lost 0.3-3.4
# points (docs/evaluation/snn-recipe, tenth round), so only the live demo trains with it.
#
# The SNN's input_centre (snn/synapse.py: the first block reads each input minus its mean
# count per bin on the training part, a bias current per first-layer neuron tied to its
# weights): the spindle afferents fire through every grasp and their level swamped their
# changes. Proprioception alone went from 0.48 to 0.55 on objects, Table I's validation from
# 0.967 to 0.979 (object-pose; objects 0.970 to 0.980) and from 0.89 to 0.94 at epoch 5, and
# the iCub spikes from 0.956 to 0.985 (docs/evaluation/snn-recipe, sixteenth round).
#
# The SNN's weight_scale: every block's initial weights (PyTorch's default draw) times this,
# 1 by default. Halved, they gained the iCub spikes about half a point (97.70 against 97.30 %
# over twenty splits; the Transformer 98.52 %), while the simulated hand, on which the recipe
# is chosen, is indifferent (docs/evaluation/snn-recipe, eighteenth round): an option for
# other hands' recordings, not the default.
DEFAULT_SETTINGS = {
    "snn": {"hidden": [128, 256, 512, 64], "neuron": dataclasses.asdict(CubaParams()),
            "quantize_weights": False, "fixed_point": False, "input_gain": "std",
            "input_centre": True, "early_weight": 0.0, "weight_scale": 1.0},
    "lstm": {"hidden": 128, "layers": 2, "downsample": 16},
    "transformer": {"d_model": 64, "heads": 4, "layers": 4, "feedforward": 256,
                    "dropout": 0.0, "downsample": 16},
}  # fmt: skip


def check_kind(kind):
    if kind not in MODEL_KINDS:
        raise ValueError("unknown model %r (one of %s)" % (kind, ", ".join(MODEL_KINDS)))
    return kind


# What a setting meant before it existed: a model file written without it is rebuilt so.
LEGACY_SETTINGS = {"snn": {"input_gain": False, "fixed_point": False, "early_weight": 0.0,
                           "input_centre": False, "weight_scale": 1.0},
                   "lstm": {},
                   "transformer": {}}  # fmt: skip
# lava-dl's Dense block bit for bit: its integer neurons and its 8-bit weights (snn/fixed.py),
# and no centring of the inputs (lava-dl's Dense block has no bias)
LAVA_DL_SETTINGS = {"quantize_weights": True, "fixed_point": True, "input_centre": False}


def settings_for(kind, overrides=None):
    """The full settings of a kind: its defaults updated with `overrides`."""
    settings = dict(DEFAULT_SETTINGS[check_kind(kind)])
    unknown = set(overrides or {}) - set(settings)
    if unknown:
        raise ValueError("unknown %s settings: %s" % (kind, ", ".join(sorted(unknown))))
    settings.update(overrides or {})
    return settings


def input_gain_rule(settings):
    """The SNN settings' input gain rule (snn.GAIN_RULES), or None for no gains; a model
    file's true (written before the rules had names) is "mean"."""
    value = settings.get("input_gain", False)
    if value is True:
        return "mean"
    if value is False or value is None:
        return None
    if value not in GAIN_RULES:
        raise ValueError("input_gain must be false or one of %s, got %r"
                         % (", ".join(GAIN_RULES), value))  # fmt: skip
    return value


def build(kind, n_inputs, n_classes, settings):
    """A fresh network of `kind` with the given full settings."""
    s = settings
    if check_kind(kind) == "snn":
        net = SpikingClassifier(
            n_inputs, n_classes, hidden=tuple(s["hidden"]), params=CubaParams(**s["neuron"]),
            quantize_weights=s["quantize_weights"], fixed_point=s["fixed_point"],
            input_gain=input_gain_rule(s) is not None, input_centre=bool(s["input_centre"]),
        )  # fmt: skip
        scale = float(s["weight_scale"])
        if not scale > 0:
            raise ValueError("weight_scale must be > 0, got %r" % s["weight_scale"])
        if scale != 1.0:
            with torch.no_grad():
                for block in net.blocks:
                    block.synapse.linear.weight.mul_(scale)
        return net
    if kind == "lstm":
        return LSTMClassifier(n_inputs, n_classes, hidden=s["hidden"], layers=s["layers"],
                              downsample=s["downsample"])  # fmt: skip
    return TransformerClassifier(
        n_inputs, n_classes, d_model=s["d_model"], heads=s["heads"], layers=s["layers"],
        feedforward=s["feedforward"], dropout=s["dropout"], downsample=s["downsample"],
    )  # fmt: skip


def loss(kind, output, labels, settings=None):
    """The kind's loss summed over the batch (SpikeRate's reduction "sum", as lava-dl), with
    the kind's full settings (the defaults if None)."""
    if kind == "snn":
        s = settings or DEFAULT_SETTINGS["snn"]
        return SpikeRate(early_weight=s["early_weight"])(output, labels)
    return F.cross_entropy(output, labels, reduction="sum")


def scores(kind, output):
    """(batch, classes) scores whose argmax is the prediction: spike counts or logits."""
    return output.sum(dim=-1) if kind == "snn" else output


def confidence(kind, output):
    """(batch, classes) scores as probabilities: softmax of logits; for the SNN each class's
    share of the output spikes (uniform when there are none)."""
    s = scores(kind, output)
    if kind != "snn":
        return torch.softmax(s, dim=-1)
    total = s.sum(dim=-1, keepdim=True)
    return torch.where(total > 0, s / total.clamp_min(1e-12), torch.full_like(s, 1 / s.shape[-1]))
