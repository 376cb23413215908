"""lava-dl's fixed-point CUBA arithmetic (slayer's leaky-integrator dynamics), trainable.

lava-dl 0.6.0 always computes the CUBA states in integers ([lava-dl] in docs/references.md), in
training too:

    decays     D_u = round(4096 alpha_u), D_v = round(4096 alpha_v)   (half to even;
               0.25 -> 1024, 0.03 -> 123), clamped to [0, 4096]
    states     U, V in units of 1/4096 (int64 here)
    input      X[t] = trunc(4096 x[t]), 4096 x computed in float32, truncated toward zero
    threshold  theta_q = trunc(64 theta) / 64 (1.25 -> 80/64), and the comparison is made
               against theta_q + eps with eps = 0.01 / 4096, so in integers
               fires iff V[t] >= 4096 theta_q + 0.01, i.e. V[t] > 64 trunc(64 theta)
               (lava-dl compares in float32, which gives the same for 0 < theta < 128)

    U[t]    = shr(U[t-1] (4096 - D_u)) + X[t]
    V[t]    = shr(Vhat[t-1] (4096 - D_v)) + U[t]
    S[t]    = V[t] > 64 trunc(64 theta)
    Vhat[t] = 0 where S[t] else V[t]

with shr(p) = sign(p) (|p| >> 12), the right shift by 12 rounding toward zero. The voltage
integrator's input is the current U itself: lava-dl passes it on as the float32 U / 4096
and scales it back by 4096, which is exact for |U| < 2^24 (states below 4096 in real
units), the range this module assumes. Real values are the integers / 4096.

Backward (lava-dl's; cuba_fixed_lif, FixedFunction): cuba.py's surrogate chain, with the
quantities of the integer forward. Given dL/dS[t]:

    v[t]   = V[t] / 4096           the real voltage before the reset (exact in float32)
    rho(v) = c / (2 tau) exp(-|v - theta_s| / tau)
             theta_s = theta_q + eps   the threshold lava-dl hands its spike function
             tau = 100 tau_grad theta_q,   c = 0.1 scale_grad
    k_u = 1 - D_u / 4096,  k_v = 1 - D_v / 4096      the quantised decays
    g_v[t] = k_v g_v[t+1] + rho(v[t]) dL/dS[t]        g_v[T] = 0
    g_u[t] = k_u g_u[t+1] + g_v[t]                    g_u[T] = 0
    dL/dx[t] = g_u[t]        trunc(4096 x) / 4096 passes the gradient straight through

(reference.backward / kernel.backward on those arguments); the reset is not differentiated,
as in the float mode. The state carried between calls, the integer (U, Vhat), takes no
gradient, nor do the decays (CubaNeuron refuses learn_decays with fixed_point).

The forward runs in C (kernel.fixed_forward, int64) for CPU float32 inputs when the
extension is built, as cuba_fixed's torch loops otherwise; both give the same integers.
"""

import torch

from . import kernel
from .params import PAPER

SCALE = 4096  # states and decays: 12 fractional bits
THRESHOLD_SCALE = 64  # the threshold's mantissa: 6 fractional bits
THRESHOLD_EPS = 0.01 / SCALE  # lava-dl's threshold_eps: Loihi's "V > threshold" in floats


def quantize_decay(decay):
    """round(4096 decay) (half to even, as torch.round), clamped to [0, 4096]."""
    return int(min(max(torch.round(torch.tensor(float(decay) * SCALE)).item(), 0), SCALE))


def threshold_mantissa(threshold):
    """trunc(64 theta): lava-dl's vThMant; theta_q = mantissa / 64."""
    return int(threshold * THRESHOLD_SCALE)


def fire_limit(threshold):
    """64 trunc(64 theta): a neuron fires iff its integer voltage V is above this."""
    return THRESHOLD_SCALE * threshold_mantissa(threshold)


def surrogate_parameters(params):
    """(theta_s, tau, c) of lava-dl's surrogate for CubaParams params: theta_s = theta_q +
    eps, tau = 100 tau_grad theta_q, c = 0.1 scale_grad (theta_q = trunc(64 theta) / 64)."""
    theta_q = threshold_mantissa(params.threshold) / THRESHOLD_SCALE
    return theta_q + THRESHOLD_EPS, 100.0 * params.tau_grad * theta_q, params.scale


def shift_right(p, bits=12):
    """sign(p) (|p| >> bits): an integer product rescaled, rounded toward zero."""
    return torch.sign(p) * (p.abs() >> bits)


def quantize_input(x):
    """trunc(4096 x), the product taken in float32."""
    return (x.to(torch.float32) * SCALE).to(torch.int64)


def cuba_fixed(x, current_decay, voltage_decay, threshold, state=None):
    """Forward of lava-dl's integer CUBA as torch loops, without gradient (cuba_fixed_lif
    is the trainable form). x: (batch, neurons, time) real-valued input; state: (U0, V0)
    int64 (batch, neurons) in units of 1/4096, or None for zeros.

    Returns (s, U, V, (U_last, Vhat_last)): spikes (float 0/1) and the integer current and
    voltage (before the reset), (batch, neurons, time) int64, in units of 1/4096."""
    xq = quantize_input(x)
    keep_u = SCALE - quantize_decay(current_decay)
    keep_v = SCALE - quantize_decay(voltage_decay)
    limit = fire_limit(threshold)
    if state is None:
        zeros = torch.zeros(xq.shape[:-1], dtype=torch.int64, device=xq.device)
        state = (zeros, zeros)
    u, v = state
    s = torch.empty(xq.shape, dtype=torch.float32, device=xq.device)
    current, voltage = torch.empty_like(xq), torch.empty_like(xq)
    for t in range(xq.shape[-1]):
        u = shift_right(u * keep_u) + xq[..., t]
        v = shift_right(v * keep_v) + u
        fired = v > limit
        current[..., t], voltage[..., t], s[..., t] = u, v, fired
        v = v.masked_fill(fired, 0)
    return s, current, voltage, (u, v)


class FixedFunction(torch.autograd.Function):
    """apply(x, u0, v0, decays, params, backend) -> (s, u_last, v_last): the integer forward
    with lava-dl's surrogate backward (module docstring). x: real inputs, time-major (batch,
    time, neurons); u0, v0: int64 (batch, neurons) states, u_last and v_last the final ones
    (no gradient); decays: (alpha_u, alpha_v) floats; params: CubaParams (threshold and
    surrogate); backend: as kernel.select."""

    @staticmethod
    def forward(ctx, x, u0, v0, decays, params, backend):
        impl = kernel.select(backend, x)
        keep_u, keep_v = (SCALE - quantize_decay(alpha) for alpha in decays)
        if impl is kernel:
            limit = fire_limit(params.threshold)
            s, v_pre, u_last, v_last = kernel.fixed_forward(x, keep_u, keep_v, limit, u0, v0)
        else:
            s, _, v, (u_last, v_last) = cuba_fixed(
                x.transpose(1, 2), *decays, params.threshold, (u0, v0)
            )
            s, v_pre = s.transpose(1, 2).to(x.dtype), (v.to(x.dtype) / SCALE).transpose(1, 2)
        ctx.impl, ctx.params, ctx.keeps = impl, params, (keep_u / SCALE, keep_v / SCALE)
        ctx.save_for_backward(v_pre, s)
        ctx.mark_non_differentiable(u_last, v_last)
        return s, u_last, v_last

    @staticmethod
    def backward(ctx, grad_s, _grad_u_last, _grad_v_last):
        v_pre, s = ctx.saved_tensors
        batch, _, n = v_pre.shape
        keep_u, keep_v = (v_pre.new_full((n,), keep) for keep in ctx.keeps)
        zeros = v_pre.new_zeros(batch, n)
        theta, tau, scale = surrogate_parameters(ctx.params)
        grad_x = ctx.impl.backward(
            grad_s, v_pre, s, None, zeros, zeros, keep_u, keep_v, theta, tau, scale, False
        )[0]
        return grad_x, None, None, None, None, None


def cuba_fixed_lif(x, current_decay, voltage_decay, params=PAPER, state=None, backend="auto"):
    """Spikes (batch, neurons, time) of lava-dl's integer CUBA-LIF neurons driven by x
    (batch, neurons, time), differentiable (FixedFunction): cuba.cuba_lif's interface with
    the integer state. current_decay, voltage_decay: floats (alpha); params: threshold and
    surrogate; state: (U0, V0) int64 (batch, neurons) in units of 1/4096, or None for zeros;
    backend: "auto", "c" or "torch" (kernel.select). Returns (s, (U_last, Vhat_last))."""
    xt = x.transpose(1, 2).contiguous()  # time-major memory (cuba.py)
    if state is None:
        zeros = torch.zeros(xt.shape[0], xt.shape[2], dtype=torch.int64, device=xt.device)
        state = (zeros, zeros)
    decays = (float(current_decay), float(voltage_decay))
    s, u_last, v_last = FixedFunction.apply(xt, *state, decays, params, backend)
    return s.transpose(1, 2), (u_last, v_last)
