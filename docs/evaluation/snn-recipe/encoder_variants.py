"""The fourth round's encoder variants (docs/evaluation/snn-recipe/README.md): the simulated
dataset encoded as `neurohand encode --bin-ms 40` does, with one receptor model changed.
An experiment, not a supported encoder: it swaps functions of encoders.trial and
encoders.spindle for the run. Each variant changes one thing on top of the package's
encoders; the fingertip variants (dir, dirbias, bias) start from the fingertip SA neurons
without their bias current (as the package was before the sixth round made the bias its
default), so that they mean what the rounds measured.

    python docs/evaluation/snn-recipe/encoder_variants.py VARIANT grasps/ OUT.npz

    base      the package's encoders (spindle draws seeded seed x 1000, as the others)
    dir       each fingertip shear axis split by direction, one channel per sign,
              relu(x) and relu(-x), each with its SA and RA neuron (the normal axis keeps
              its pair): 135 inputs in place of 111
    dirbias   dir, and the fingertip SA neurons' threshold moved from 0.76 N to 0.04 N:
              0.72 N added to each directional channel (its RA neuron sees no change)
    bias      the same threshold without the split: each axis's channel is |x| + 0.72 N
              (its RA neuron sees |d|x|/dt|, which is |dx/dt| away from zero crossings)
    skinbias  the skin's SA neurons' threshold moved from 0.32 N to 0.04 N, as the
              fingertips' are: a bias current of 3.32 mV/ms (3.8 - 12 per N x 0.04 N)
    pop4      four Ia and four II afferents per stretch sensor in place of one each, with
              independent draws: 141 inputs
    antagonist  each finger's flexor spindles beside its extensor's: a second Ia and II
              pair per stretch sensor driven by the antagonist muscle's length 1 - L (and
              so its velocity -dL/dt), independent draws: 20 spindle inputs in place of 10
    gamma16   the spindle afferents' Poisson draws replaced by a gamma renewal process of
              order 16 (the same rates; interspike intervals with a coefficient of
              variation of 0.25 in place of 1)
    rest      the spindles with the resting discharge they had before the eleventh round
              (Ia 50, II 80 imp/s at the rest length: REST_HZ); `antagonist-rest` both

The rounds before the eleventh ran with those resting rates, which were the package's then:
`rest` reproduces their `base`, `antagonist-rest` their `antagonist`.
"""

import sys

import numpy as np

from neurohand.dataset.manifest import open_dataset
from neurohand.dataset.spikes import save_spikes
from neurohand.encoders import batch
from neurohand.encoders import spindle as spindle_encoding
from neurohand.encoders import trial as trial_encoding
from neurohand.encoders.currents import DEFAULT_GAINS, Gains
from neurohand.encoders.hand import encode_trial
from neurohand.layout import FINGERTIPS, Layout

SA_SHIFT_N = 0.72  # 5 per N x (0.04 + 0.72) N = 3.8 mV/ms, the SA rheobase
STRETCH_SENSORS = trial_encoding.STRETCH_SENSORS


def variant_encoding(variant):
    directional = variant.startswith("dir")
    shift = SA_SHIFT_N if variant in ("dirbias", "bias") else 0.0
    population = 4 if variant == "pop4" else 1
    antagonist = variant == "antagonist"
    if antagonist:
        population = 2  # per kind: the extensor's afferent (k 0), the flexor's (k 1)
    fingertip_variant = variant in ("dir", "dirbias", "bias")
    gains = Gains(sa_fingertip_bias=0.0) if fingertip_variant else DEFAULT_GAINS
    if variant == "skinbias":
        gains = Gains(sa_skin_bias=3.32)
    signs = ("+", "-") if directional else ("",)
    layout = Layout(fingertips=tuple(f + s for f in FINGERTIPS for s in signs))

    def fingertip_values(v):
        if not directional:
            return np.abs(v) + shift if shift else v
        columns = []
        for s in range(len(FINGERTIPS)):
            x, y, z = v[:, 3 * s], v[:, 3 * s + 1], v[:, 3 * s + 2]
            plus = [np.maximum(x, 0), np.maximum(y, 0), np.maximum(z, 0)]
            minus = [np.maximum(-x, 0), np.maximum(-y, 0)]
            columns += [c + shift for c in plus + minus] + [0 * z]
        return np.stack(columns, axis=1)

    def trial_spikes(trial, layout_=None, seed=0):
        streams = trial_encoding.hand_streams(trial, Layout())
        if "fingertip" in streams:
            t, v = streams["fingertip"]
            streams["fingertip"] = (t, fingertip_values(v))
        spikes = encode_trial(streams, trial.duration_s, layout, gains)
        neuron, time_s = [spikes.neuron.astype(np.int64)], [spikes.time_s]
        t, lengths = trial_encoding.stretch_lengths(trial)
        for k in range(population):  # per sensor: the Ia afferents, then the II
            muscle = 1.0 - lengths if antagonist and k == 1 else lengths
            ids, times = spindle_encoding.encode_stretch(t, muscle, seed=seed * 1000 + k)
            kind = ids % 2
            neuron.append(layout.n_neurons + (ids - kind) * population + kind * population + k)
            time_s.append(times)
        return np.concatenate(neuron), np.concatenate(time_s)

    def input_neurons(*args, **kwargs):
        names = layout.neuron_names()
        groups = [trial_encoding._host_group(layout, n) for n in layout.neurons]
        for i in range(STRETCH_SENSORS):
            for afferent in ("Ia", "II"):
                names += ["stretch%d.%s.%d" % (i, afferent, k) for k in range(population)]
                groups += ["proprio"] * population
        return names, groups

    return trial_spikes, input_neurons


def use_gamma_intervals(order):
    """Make the firmware module's Exp(1) draw a Gamma(order) / order draw."""
    module = spindle_encoding._spindle
    draw_exp = module.draw_exp
    module.draw_exp = lambda: max(1, sum(draw_exp() for _ in range(order)) // order)


REST_HZ = {"ia_base_hz": 50.0, "ii_base_hz": 80.0}


def main(variant, folder, out):
    if variant.endswith("rest"):
        spindle_encoding.DEFAULT_PARAMS.update(REST_HZ)
        variant = variant[: -len("rest")].rstrip("-") or "base"
    if variant == "gamma16":
        use_gamma_intervals(16)
    else:
        trial_encoding.trial_spikes, trial_encoding.input_neurons = variant_encoding(variant)
    tensor = batch.encode_dataset(open_dataset(folder), bin_ms=40.0, workers=2)
    save_spikes(out, tensor)
    print(variant, tensor.spikes.shape)


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] not in (
        "base",
        "dir",
        "dirbias",
        "bias",
        "skinbias",
        "pop4",
        "antagonist",
        "gamma16",
        "rest",
        "antagonist-rest",
    ):
        raise SystemExit(__doc__)
    main(*sys.argv[1:4])
