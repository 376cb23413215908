"""The dense synapse of lava-dl's block.cuba.Dense, and its optional 8-bit weight format.

    z[b, j, t] = sum_i W[j, i] x[b, i, t]         no bias

W is (out, in) with PyTorch's default init, U(-1/sqrt(in), 1/sqrt(in)) (kaiming_uniform
with a = sqrt(5); lava-dl's synapse is a 1x1x1 Conv3d, which draws the same). x and z are
(batch, neurons, time); z comes out with time-major memory (cuba.py), ready for the neuron.

quantize=True applies lava-dl's default weight format (neuron.quantize_8bit with its scale
64) in every forward:

    W_q = clamp(round(32 W) / 32, -4, 254 / 64)      step 1/32, 8 bits

with a straight-through gradient for the rounding (the clamp passes no gradient outside its
range, as in lava-dl). Off by default here: the paper trains on a GPU without saying.

input_gain=True gives the synapse a fixed gain g_i per input (a buffer, set by the trainer
from the training data: network.input_gains), folded into the weights the forward uses:

    W_eff[j, i] = W[j, i] g_i          (then quantised, when quantize is on)

so the block still takes the raw spike counts, and what a neuromorphic target receives is
one ordinary weight matrix (nir_export reads `weight`). It preconditions the first layer:
inputs that fire 50 times more often than others no longer dominate its drive at the start
of training, nor the size of its weight updates.

input_centre=True gives it a fixed mean count m_i per input (a buffer, set by the trainer
from the training data: each channel's mean count per bin), subtracted before the weights:

    z[b, j, t] = sum_i W_eff[j, i] (x[b, i, t] - m_i) = (W_eff x)[j] + b_j,
    b_j = -sum_i W_eff[j, i] m_i

so each first-layer neuron reads how far each input is from its usual count: a constant
bias current per neuron, tied to its weights (nir_export writes it as an Affine's bias). A
tonic input (a spindle afferent firing through the whole grasp) then drives the layer by its
changes, not by its level (docs/evaluation/snn-recipe, sixteenth round).
"""

import torch
import torch.nn.functional as F

WEIGHT_STEP = 1.0 / 32
WEIGHT_MIN, WEIGHT_MAX = -256.0 / 64, 254.0 / 64


class _RoundSTE(torch.autograd.Function):
    @staticmethod
    def forward(ctx, w, step):
        return torch.round(w / step) * step

    @staticmethod
    def backward(ctx, grad):
        return grad, None


def quantize_8bit(weight):
    """lava-dl's 8-bit weights: multiples of 1/32 in [-4, 254/64], straight-through."""
    return _RoundSTE.apply(weight, WEIGHT_STEP).clamp(WEIGHT_MIN, WEIGHT_MAX)


class Dense(torch.nn.Module):
    def __init__(self, n_in, n_out, quantize=False, input_gain=False, input_centre=False):
        super().__init__()
        self.linear = torch.nn.Linear(n_in, n_out, bias=False)
        self.quantize = quantize
        if input_gain:
            self.register_buffer("input_gain", torch.ones(n_in))
        else:
            self.input_gain = None
        if input_centre:
            self.register_buffer("input_centre", torch.zeros(n_in))
        else:
            self.input_centre = None

    @property
    def weight(self):
        """The weights the forward uses: W diag(g), quantised when quantize is on."""
        w = self.linear.weight
        if self.input_gain is not None:
            w = w * self.input_gain
        return quantize_8bit(w) if self.quantize else w

    @property
    def bias(self):
        """b = -W_eff m (n_out,) with input_centre, else None."""
        return self._bias(self.weight)

    def _bias(self, weight):
        return None if self.input_centre is None else -(weight @ self.input_centre)

    def forward(self, x):
        """x (batch, n_in, time) -> z (batch, n_out, time)."""
        weight = self.weight  # W diag(g), quantised: built once per forward
        return F.linear(x.transpose(1, 2), weight, self._bias(weight)).transpose(1, 2)
