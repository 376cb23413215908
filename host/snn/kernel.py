"""The C kernel of the CUBA-LIF recurrence (csrc/cuba.c) with reference.py's signatures,
and of lava-dl's integer forward (fixed_forward, fixed.py's arithmetic).

CPU float32 only; inputs are made time-major contiguous, (batch, steps, neurons). The
forward gives the same spikes and states as reference.forward bit for bit, fixed_forward
the same as fixed.cuba_fixed; the backward the same gradients up to float rounding (its
surrogate exponential is a polynomial, and the decay gradients are summed in double). One
thread: the results do not depend on torch.set_num_threads.
"""

import sys

import torch

from . import reference
from .params import surrogate_constants

try:
    from .. import _cuba
except ImportError:  # not built: cuba.py and fixed.py fall back to the torch loops
    _cuba = None

AVAILABLE = _cuba is not None
_this = sys.modules[__name__]  # what select returns for the kernel


def usable(*tensors):
    """Whether the kernel can run on these tensors (built, CPU, float32)."""
    return AVAILABLE and all(t.device.type == "cpu" and t.dtype == torch.float32 for t in tensors)


def select(backend, *tensors):
    """The module that runs these tensors: this one (the C kernel) or reference (the torch
    loops). backend: "auto" (the kernel where usable), "c" (an error where it is not) or
    "torch"."""
    if backend == "auto":
        return _this if usable(*tensors) else reference
    if backend == "c":
        if not usable(*tensors):
            raise ValueError("the C kernel needs the built extension and CPU float32 tensors")
        return _this
    if backend == "torch":
        return reference
    raise ValueError("backend must be 'auto', 'c' or 'torch', not %r" % (backend,))


def _ptr(tensor, ctype="float *"):
    return _cuba.ffi.cast(ctype, tensor.data_ptr()) if tensor is not None else _cuba.ffi.NULL


def _c(tensor):
    return tensor.detach().contiguous()


def forward(x, keep_u, keep_v, threshold, u0, v0, keep_current=False):
    """As reference.forward."""
    x, keep_u, keep_v = _c(x), _c(keep_u), _c(keep_v)
    batch, steps, n = x.shape
    u_last = u0.detach().clone(memory_format=torch.contiguous_format)
    v_last = v0.detach().clone(memory_format=torch.contiguous_format)
    s, v_pre = torch.empty_like(x), torch.empty_like(x)
    u = torch.empty_like(x) if keep_current else None
    _cuba.lib.nh_cuba_forward(
        batch, steps, n, _ptr(x), _ptr(keep_u), _ptr(keep_v), float(threshold),
        _ptr(u_last), _ptr(v_last), _ptr(s), _ptr(u), _ptr(v_pre),
    )  # fmt: skip
    return s, u, v_pre, u_last, v_last


def fixed_forward(x, keep_u, keep_v, limit, u0, v0):
    """lava-dl's integer forward, time-major: x (batch, steps, n) real inputs; keep_u, keep_v:
    the integers 4096 - round(4096 alpha); limit: 64 trunc(64 theta), fires iff V > limit;
    u0, v0: int64 (batch, n) states in units of 1/4096. Returns (s, v_pre, u_last, v_last):
    spikes, the voltage before the reset V / 4096 (float32) and the final integer U, Vhat."""
    x = _c(x)
    batch, steps, n = x.shape
    u_last = u0.detach().to(torch.int64, memory_format=torch.contiguous_format, copy=True)
    v_last = v0.detach().to(torch.int64, memory_format=torch.contiguous_format, copy=True)
    s, v_pre = torch.empty_like(x), torch.empty_like(x)
    _cuba.lib.nh_cuba_fixed_forward(
        batch, steps, n, _ptr(x), int(keep_u), int(keep_v), int(limit),
        _ptr(u_last, "int64_t *"), _ptr(v_last, "int64_t *"), _ptr(s), _ptr(v_pre),
    )  # fmt: skip
    return s, v_pre, u_last, v_last


def backward(grad_s, v_pre, s, u, u0, v0, keep_u, keep_v, threshold, tau, scale, decay_grads):
    """As reference.backward (the decay gradients are returned in float32)."""
    grad_s, v_pre, s = _c(grad_s), _c(v_pre), _c(s)
    u0, v0, keep_u, keep_v = _c(u0), _c(v0), _c(keep_u), _c(keep_v)
    batch, steps, n = grad_s.shape
    inv_tau, peak = surrogate_constants(tau, scale)
    grad_x = torch.empty_like(grad_s)
    grad_u0, grad_v0 = torch.empty_like(u0), torch.empty_like(v0)
    scratch = torch.empty(2, n, dtype=torch.float32)
    ga_u = ga_v = None
    if decay_grads:
        u = _c(u)
        ga_u = torch.zeros(n, dtype=torch.float64)
        ga_v = torch.zeros(n, dtype=torch.float64)
    _cuba.lib.nh_cuba_backward(
        batch, steps, n, _ptr(grad_s), _ptr(v_pre), _ptr(s), _ptr(u if decay_grads else None),
        _ptr(u0), _ptr(v0), _ptr(keep_u), _ptr(keep_v), float(threshold), inv_tau, peak,
        _ptr(grad_x), _ptr(grad_u0), _ptr(grad_v0), _ptr(ga_u, "double *"),
        _ptr(ga_v, "double *"), _ptr(scratch[0]), _ptr(scratch[1]),
    )  # fmt: skip
    if decay_grads:
        ga_u, ga_v = ga_u.float(), ga_v.float()
    return grad_x, grad_u0, grad_v0, ga_u, ga_v
