"""The paper's classifier: dense CUBA-LIF blocks as lava-dl's slayer.block.cuba.Dense.

A block, for x (batch, n_in, time):

    z = W x                       synapse.Dense: no bias, optional 8-bit weights
    s = CUBA-LIF(z)               cuba.CubaNeuron
    out[t] = s[t-1], out[0] = 0   one-step delay shift (lava-dl's delay_shift=True): the
                                  step a spike needs to reach the next layer

The network (paper, "Neuromorphic Classifier"): inputs -> 128 -> 256 -> 512 -> 64 ->
n_classes blocks, the paper's neuron parameters (params.PAPER) by default; the output
layer is a block like the others (its spikes are delayed too, so an input at step t can
first show at the output at step t + 5). The prediction is the output neuron with the
most spikes (argmax of the counts; ties go to the lowest index).

Blocks also run on a carried state (u, v, last spikes) for streaming (stream.py).
Options (off by default): 8-bit weights, learnable decays, lava-dl's fixed-point neurons,
and per-input gains of the first block (synapse.py), which input_gains() sets from training
data so that every input channel varies as much as the average channel:

    g_i = clip(mean_k s_k / s_i, 1/64, 64)      s_i: the standard deviation of channel i's
                                                 count per bin, over the training trials'
                                                 bins (g_i = 1 for a channel that never
                                                 changes)

A channel's information is in how its count varies, not in its mean. The "mean" rule
(g_i = clip(mean_k m_k / m_i, 1/64, 64), m_i the channel's mean count), an equal mean drive,
leaves a sparse channel's variation large and a tonic one's small: on the simulated hand's
training trials the skin accelerometers' RA neurons (0.014 spikes per 40 ms bin) varied 12
times as much as the spindle afferents (3.9 per bin, firing at rest too) after its gains
(docs/evaluation/snn-recipe, fourth round). Model files whose settings say input_gain true
were fitted with it.
"""

import torch

from .cuba import CubaNeuron
from .params import PAPER
from .synapse import Dense

PAPER_HIDDEN = (128, 256, 512, 64)


def delay_shift(s, last=None):
    """out[t] = s[t-1] along the time axis of s (batch, neurons, time); out[0] = last (the
    final spikes of a previous chunk) or 0. Keeps time-major memory."""
    st = s.transpose(1, 2)
    first = st.new_zeros(st.shape[0], 1, st.shape[2]) if last is None else last[:, None]
    return torch.cat([first, st[:, :-1]], dim=1).transpose(1, 2)


GAIN_LIMIT = 64.0  # a channel seen firing a handful of times must not get a huge gain


GAIN_RULES = ("std", "mean")


def input_gains(counts, rule="std"):
    """g (channels,) float32 from training inputs (samples, channels, bins) by one of
    GAIN_RULES: see above."""
    if rule not in GAIN_RULES:
        raise ValueError("unknown input gain rule %r (one of %s)" % (rule, ", ".join(GAIN_RULES)))
    x = torch.as_tensor(counts, dtype=torch.float64)
    m = x.std(dim=(0, 2), correction=0) if rule == "std" else x.mean(dim=(0, 2))
    g = torch.where(m > 0, m.mean() / m.clamp_min(1e-30), torch.ones_like(m))
    return g.clamp(1.0 / GAIN_LIMIT, GAIN_LIMIT).to(torch.float32)


class DenseBlock(torch.nn.Module):
    def __init__(self, n_in, n_out, params=PAPER, quantize_weights=False, learn_decays=False,
                 delay=True, backend="auto", fixed_point=False, input_gain=False,
                 input_centre=False):  # fmt: skip
        super().__init__()
        self.synapse = Dense(n_in, n_out, quantize=quantize_weights, input_gain=input_gain,
                             input_centre=input_centre)  # fmt: skip
        self.neuron = CubaNeuron(params, learn_decays, backend, fixed_point)
        self.delay = delay

    def run(self, x, state=None):
        """x (batch, n_in, time), state (u, v, last) or None -> (out, new state)."""
        u_v, last = (None, None) if state is None else (state[:2], state[2])
        s, (u, v) = self.neuron(self.synapse(x), u_v)
        out = delay_shift(s, last) if self.delay else s
        return out, (u, v, s[..., -1])

    def forward(self, x):
        return self.run(x)[0]


class SpikingClassifier(torch.nn.Module):
    """inputs -> hidden... -> n_classes dense CUBA-LIF blocks.

    quantize_weights: lava-dl's 8-bit weights (synapse.py), off by default; learn_decays:
    learnable shared decays per layer (cuba.CubaNeuron), off by default; backend: "auto" (C
    kernel for CPU float32, torch loops otherwise), "c" or "torch"; fixed_point: lava-dl's
    integer neurons (fixed.py: lava-dl's forward bit for bit, trained with its surrogate
    backward; not with learn_decays; with quantize_weights the synapse sums are exact in its
    1/4096 units, as lava-dl pairs them: lava-dl's Dense block); input_gain: per-input gains of the
    first block (all 1 until set_input_gain); input_centre: the first block reads each input
    minus its mean count (all 0 until set_input_centre; synapse.py)."""

    def __init__(self, n_inputs, n_classes, hidden=PAPER_HIDDEN, params=PAPER,
                 quantize_weights=False, learn_decays=False, backend="auto",
                 fixed_point=False, input_gain=False, input_centre=False):  # fmt: skip
        super().__init__()
        sizes = [n_inputs, *hidden, n_classes]
        self.blocks = torch.nn.ModuleList(
            DenseBlock(a, b, params, quantize_weights, learn_decays, True, backend, fixed_point,
                       input_gain=input_gain and k == 0, input_centre=input_centre and k == 0)
            for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:]))
        )  # fmt: skip

    def set_input_gain(self, gain):
        """Set the first block's per-input gains (the network must have input_gain=True)."""
        buffer = self.blocks[0].synapse.input_gain
        if buffer is None:
            raise ValueError("this network was built without input_gain")
        buffer.copy_(torch.as_tensor(gain, dtype=buffer.dtype))

    def set_input_centre(self, mean):
        """Set the first block's per-input mean counts (the network must have input_centre)."""
        buffer = self.blocks[0].synapse.input_centre
        if buffer is None:
            raise ValueError("this network was built without input_centre")
        buffer.copy_(torch.as_tensor(mean, dtype=buffer.dtype))

    def forward(self, x):
        """Input spikes (batch, n_inputs, time) -> output spikes (batch, n_classes, time)."""
        for block in self.blocks:
            x = block(x)
        return x

    def predict(self, x):
        """Class of each sample: the output neuron with the most spikes."""
        return predict(self(x))


def predict(spikes):
    """argmax over classes of the spike counts of (batch, classes, time) spikes."""
    return spikes.sum(dim=-1).argmax(dim=-1)
