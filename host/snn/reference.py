"""The CUBA-LIF recurrence and its surrogate-gradient backward in plain torch: the executable
statement of cuba.py's equations, which the C kernel (kernel.py) reproduces.

All tensors here are time-major, (batch, steps, neurons), with the neurons of one step
contiguous; states are (batch, neurons); keep_u = 1 - alpha_u and keep_v = 1 - alpha_v are
per-neuron tensors (neurons,) of the same dtype. Any device, float32 or float64: these
loops are also the path for CUDA tensors and for float64 checks.
"""

import torch

from .params import surrogate


def forward(x, keep_u, keep_v, threshold, u0, v0, keep_current=False):
    """Run the recurrence. Returns (s, u, v, u_last, v_last): spikes (0/1), the currents
    (None unless keep_current), the voltages before the reset, and the final current and
    post-reset voltage (batch, neurons), from which a next call continues.

        u[t] = keep_u u[t-1] + x[t]
        v[t] = keep_v vhat[t-1] + u[t]
        s[t] = v[t] > theta
        vhat[t] = 0 where s[t] else v[t]
    """
    s = torch.empty_like(x)
    v_pre = torch.empty_like(x)
    u_all = torch.empty_like(x) if keep_current else None
    u, v = u0, v0
    for t in range(x.shape[1]):
        u = keep_u * u + x[:, t]
        v = keep_v * v + u
        fired = v > threshold
        s[:, t] = fired
        v_pre[:, t] = v
        if u_all is not None:
            u_all[:, t] = u
        v = v.masked_fill(fired, 0.0)
    return s, u_all, v_pre, u, v


def reverse_filter(g_out, keep):
    """The adjoint of y[t] = keep y[t-1] + x[t]: g[t] = keep g[t+1] + g_out[t], g[T] = 0."""
    g = torch.empty_like(g_out)
    g_t = torch.zeros_like(g_out[:, 0])
    for t in range(g_out.shape[1] - 1, -1, -1):
        g_t = keep * g_t + g_out[:, t]
        g[:, t] = g_t
    return g


def backward(grad_s, v_pre, s, u, u0, v0, keep_u, keep_v, threshold, tau, scale, decay_grads):
    """The reverse filters of cuba.py's gradient chain. Returns (grad_x, grad_u0, grad_v0,
    grad_alpha_u, grad_alpha_v); the last two are per-neuron (neurons,) sums over batch and
    time, or None unless decay_grads (then u must be the forward's currents).

        g_v[t] = keep_v g_v[t+1] + rho(v[t]) grad_s[t]
        g_u[t] = keep_u g_u[t+1] + g_v[t]            grad_x[t] = g_u[t]
        grad_u0 = keep_u g_u[0]                      grad_v0 = keep_v g_v[0]
        grad_alpha_u = -sum g_u[t] u[t-1]            grad_alpha_v = -sum g_v[t] vhat[t-1]
    """
    g_v = reverse_filter(surrogate(v_pre, threshold, tau, scale) * grad_s, keep_v)
    g_u = reverse_filter(g_v, keep_u)
    grad_alpha_u = grad_alpha_v = None
    if decay_grads:
        grad_alpha_u = -(g_u * _previous(u, u0)).sum(dim=(0, 1))
        grad_alpha_v = -(g_v * _previous(v_pre * (1.0 - s), v0)).sum(dim=(0, 1))
    return g_u, keep_u * g_u[:, 0], keep_v * g_v[:, 0], grad_alpha_u, grad_alpha_v


def _previous(y, y0):
    """y[t-1] for t = 0 .. T-1, with y[-1] = y0."""
    return torch.cat([y0[:, None], y[:, :-1]], dim=1)


class LeakyFilter(torch.autograd.Function):
    """The linear part of each recurrence on its own, y[t] = (1 - alpha) y[t-1] + x[t] from
    y[-1] = y0, with the backward that cuba.py's chain is made of: grad_x = reverse_filter(
    grad_y, 1 - alpha), grad_y0 = (1 - alpha) grad_x[0], grad_alpha = -sum grad_x[t] y[t-1].
    Differentiable for real, so torch.autograd.gradcheck can check those pieces.
    apply(x (batch, time, n), alpha (n,), y0 (batch, n)) -> y (batch, time, n)."""

    @staticmethod
    def forward(ctx, x, alpha, y0):
        keep = 1.0 - alpha
        y = torch.empty_like(x)
        y_t = y0
        for t in range(x.shape[1]):
            y_t = keep * y_t + x[:, t]
            y[:, t] = y_t
        ctx.save_for_backward(y, y0, keep)
        return y

    @staticmethod
    def backward(ctx, grad_y):
        y, y0, keep = ctx.saved_tensors
        g = reverse_filter(grad_y, keep)
        return g, -(g * _previous(y, y0)).sum(dim=(0, 1)), keep * g[:, 0]
