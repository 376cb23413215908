"""CUBA-LIF neurons with SLAYER's surrogate gradient, as lava-dl's slayer.neuron.cuba
(docs/references.md [lava-dl]), in floating point (fixed.py has lava-dl's integer arithmetic).

Shapes follow lava-dl: x and s are (batch, neurons, time). In memory the time axis is
outermost within a sample (strides (T N, 1, N)): the neurons of one step are contiguous, as
a Linear layer applied to (batch, time, neurons) produces them and as the recurrence reads
them. Other strides are accepted (copied once).

Forward, per sample and neuron, steps t = 0 .. T-1, from u[-1] = u0 and vhat[-1] = v0
(zero unless a state is passed in):

    u[t]    = (1 - alpha_u) u[t-1] + x[t]        current; never reset
    v[t]    = (1 - alpha_v) vhat[t-1] + u[t]     voltage, from the new current
    s[t]    = 1 if v[t] > theta else 0           fires strictly above the threshold
    vhat[t] = v[t] (1 - s[t])                    reset to 0 where it fired

No bias, no refractory period. Each product and sum is rounded once, in this order. The
strict comparison is lava-dl's (Loihi fires iff v > theta). lava-dl in addition quantises
theta to 1/64 (trunc(64 theta) / 64) and the inputs and states to 1/4096, which this float
mode does not: fixed_point=True (fixed.py) runs that arithmetic.

Backward (SLAYER, as lava-dl computes it). Given dL/ds[t], with kappa = 1 - alpha:

    dS/dv[t] := rho(v[t]) = c / (2 tau) exp(-|v[t] - theta| / tau)    (v before the reset;
                tau = 100 tau_grad theta, c = 0.1 scale_grad: params.py)
    d vhat[t] / d v[t] := 1     the reset is not differentiated: the term -v[t] s[t] is
                                 treated as a constant, so the filter runs through spikes
    g_v[t] = dL/dv[t] = kappa_v g_v[t+1] + rho(v[t]) dL/ds[t]          g_v[T] = 0
    g_u[t] = dL/du[t] = kappa_u g_u[t+1] + g_v[t]                      g_u[T] = 0
    dL/dx[t] = g_u[t]
    dL/du0 = kappa_u g_u[0]        dL/dv0 = kappa_v g_v[0]

i.e. the linear reverse filters g[t] = (1 - alpha) g[t+1] + g_out[t], first through the
voltage recurrence, then through the current recurrence. With learnable decays (alpha in
real units, per neuron or shared), the gradients are the true partial derivatives of the
forward above along the same chain:

    dL/dalpha_u = -sum_{b,t} g_u[t] u[t-1]        dL/dalpha_v = -sum_{b,t} g_v[t] vhat[t-1]

with vhat the post-reset voltage and the t = 0 terms from the initial state. (lava-dl's
leaky-integrator backward instead returns +sum g[t+1] y[t] with y the pre-reset voltage,
for its decay parameter stored as 4096 alpha: about -4096 times the true value, lava-dl
issue 383; it is not reproduced here.)

The decays are used as given. lava-dl itself runs this forward in integers and its
backward filters with the quantised decays, 1 - round(4096 alpha) / 4096 (0.03 ->
123/4096 = 0.030029...), on the integer forward's voltages: CubaNeuron(fixed_point=True)
(fixed.cuba_fixed_lif) does both, as fixed.py states.

Implementations: the C kernel (kernel.py) for CPU float32 tensors, the torch loops of
reference.py otherwise (CUDA, float64) or when backend="torch".
"""

import torch

from . import kernel
from .fixed import cuba_fixed_lif
from .params import PAPER


class CubaFunction(torch.autograd.Function):
    """(x, alpha_u, alpha_v, u0, v0) -> (s, u_last, v_last), time-major (batch, time,
    neurons). alpha_u, alpha_v: (1,) shared or (neurons,) tensors. u_last and v_last (the
    state after the last step) carry no gradient."""

    @staticmethod
    def forward(ctx, x, alpha_u, alpha_v, u0, v0, params, backend):
        impl = kernel.select(backend, x, u0, v0)
        n = x.shape[-1]
        keep_u = (1.0 - alpha_u.detach().to(x.dtype)).expand(n)
        keep_v = (1.0 - alpha_v.detach().to(x.dtype)).expand(n)
        decay_grads = ctx.needs_input_grad[1] or ctx.needs_input_grad[2]
        s, u, v_pre, u_last, v_last = impl.forward(
            x, keep_u, keep_v, params.threshold, u0, v0, keep_current=decay_grads
        )
        ctx.impl, ctx.params, ctx.decay_grads = impl, params, decay_grads
        ctx.alpha_shapes = (alpha_u.shape, alpha_v.shape)
        ctx.save_for_backward(v_pre, s, u, u0, v0, keep_u, keep_v)
        ctx.mark_non_differentiable(u_last, v_last)
        return s, u_last, v_last

    @staticmethod
    def backward(ctx, grad_s, _grad_u_last, _grad_v_last):
        v_pre, s, u, u0, v0, keep_u, keep_v = ctx.saved_tensors
        p = ctx.params
        grad_x, grad_u0, grad_v0, ga_u, ga_v = ctx.impl.backward(
            grad_s, v_pre, s, u, u0, v0, keep_u, keep_v,
            p.threshold, p.tau, p.scale, ctx.decay_grads,
        )  # fmt: skip
        if ctx.decay_grads:
            ga_u = ga_u.sum(0, keepdim=True) if ctx.alpha_shapes[0].numel() == 1 else ga_u
            ga_v = ga_v.sum(0, keepdim=True) if ctx.alpha_shapes[1].numel() == 1 else ga_v
            ga_u, ga_v = ga_u.reshape(ctx.alpha_shapes[0]), ga_v.reshape(ctx.alpha_shapes[1])
        return grad_x, ga_u, ga_v, grad_u0, grad_v0, None, None


def time_major(x):
    """(batch, neurons, time) -> the contiguous (batch, time, neurons) tensor (a view when
    the memory already has that order)."""
    return x.transpose(1, 2).contiguous()


def cuba_lif(x, alpha_u, alpha_v, params=PAPER, state=None, backend="auto"):
    """Spikes (batch, neurons, time) of CUBA-LIF neurons driven by x (batch, neurons, time).

    alpha_u, alpha_v: decays, floats or tensors (1,) / (neurons,) (give tensors that require
    grad to learn them); params: threshold and surrogate (alpha_* here override its decays);
    state: (u0, v0), each (batch, neurons), or None for zeros. Returns (s, (u_last, v_last)).
    The returned s has time-major memory (see the module docstring)."""
    xt = time_major(x)
    batch, _, n = xt.shape
    alpha_u = torch.as_tensor(alpha_u, dtype=xt.dtype, device=xt.device).reshape(-1)
    alpha_v = torch.as_tensor(alpha_v, dtype=xt.dtype, device=xt.device).reshape(-1)
    if state is None:
        zeros = xt.new_zeros(batch, n)
        state = (zeros, zeros)
    s, u_last, v_last = CubaFunction.apply(xt, alpha_u, alpha_v, *state, params, backend)
    return s.transpose(1, 2), (u_last, v_last)


class CubaNeuron(torch.nn.Module):
    """A population of CUBA-LIF neurons (the module form of cuba_lif).

    learn_decays: make alpha_u and alpha_v learnable parameters, shared by the population
    (shape (1,); lava-dl's shared_param), clamped to [0, 1] before each use (as lava-dl
    clamps them); off by default, as the paper gives fixed decays.

    fixed_point: run lava-dl's integer arithmetic instead (fixed.cuba_fixed_lif): spikes
    and states bit for bit lava-dl's, trained through lava-dl's surrogate backward (fixed.py
    states it); its state is the integer (U, V) in units of 1/4096. Not with learn_decays
    (the integer decays round(4096 alpha) take no gradient there)."""

    def __init__(self, params=PAPER, learn_decays=False, backend="auto", fixed_point=False):
        super().__init__()
        if learn_decays and fixed_point:
            raise ValueError(
                "learn_decays and fixed_point cannot be combined: lava-dl's integer neurons "
                "train with fixed decays here (fixed.py)"
            )
        self.params = params
        self.backend = backend
        self.fixed_point = fixed_point
        alpha_u = torch.tensor([params.current_decay])
        alpha_v = torch.tensor([params.voltage_decay])
        if learn_decays:
            self.alpha_u = torch.nn.Parameter(alpha_u)
            self.alpha_v = torch.nn.Parameter(alpha_v)
        else:
            self.register_buffer("alpha_u", alpha_u)
            self.register_buffer("alpha_v", alpha_v)

    def forward(self, x, state=None):
        """x (batch, neurons, time) -> (spikes (batch, neurons, time), final state)."""
        if self.fixed_point:
            decays = float(self.alpha_u), float(self.alpha_v)
            return cuba_fixed_lif(x, *decays, self.params, state, self.backend)
        if isinstance(self.alpha_u, torch.nn.Parameter):
            with torch.no_grad():
                self.alpha_u.clamp_(0.0, 1.0)
                self.alpha_v.clamp_(0.0, 1.0)
        return cuba_lif(x, self.alpha_u, self.alpha_v, self.params, state, self.backend)
