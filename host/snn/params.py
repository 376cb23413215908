"""Parameters of the CUBA-LIF neurons and of SLAYER's surrogate gradient.

Paper (Table "SNN Parameters"; docs/references.md [paper]): threshold 1.25, current decay 0.25,
voltage decay 0.03, tau_grad 0.03, scale_grad 3 (the true / false rates of the loss are in
loss.py). As in lava-dl, the decays are fractions lost per step (alpha = 1 - keep factor),
and the surrogate's width and height follow from tau_grad and scale_grad:

    tau = 100 tau_grad theta        (paper: 3.75)
    c   = 0.1 scale_grad            (paper: 0.3)
    dS/dv = c / (2 tau) exp(-|v - theta| / tau)      (peak at theta: c / (2 tau) = 0.04)
"""

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class CubaParams:
    threshold: float = 1.25
    current_decay: float = 0.25
    voltage_decay: float = 0.03
    tau_grad: float = 0.03
    scale_grad: float = 3.0

    @property
    def tau(self):
        """Width of the surrogate derivative, in voltage units: 100 tau_grad theta."""
        return 100.0 * self.tau_grad * self.threshold

    @property
    def scale(self):
        """Scale c of the surrogate derivative: 0.1 scale_grad."""
        return 0.1 * self.scale_grad


PAPER = CubaParams()


def surrogate(v, threshold, tau, scale):
    """dS/dv = c / (2 tau) exp(-|v - theta| / tau), elementwise on a tensor of voltages.

    Evaluated as exp(-|v - theta| (1 / tau)) (c / (2 tau)), with the two constants rounded to
    the tensor's precision once: the order that the C kernel follows (csrc/cuba.c)."""
    inv_tau, peak = surrogate_constants(tau, scale)
    return torch.exp((v - threshold).abs() * -inv_tau) * peak


def surrogate_constants(tau, scale):
    """(1 / tau, c / (2 tau)) as Python floats."""
    return 1.0 / tau, scale / (2.0 * tau)
