"""SLAYER's spike-rate loss (lava-dl slayer.loss.SpikeRate, without a moving window), with an
optional weighting of early spikes.

For output spikes s (batch, classes, time) and labels y (batch,):

    w[t]       = 1 + a (1 - t / T),  t = 0 .. T-1          weight of step t; a = early_weight
    r[b, k]    = sum_t w[t] s[b, k, t] / sum_t w[t]       rate of each output neuron
    rhat[b, k] = true_rate if k == y[b] else false_rate    paper: 0.5 and 0.1
    L = sum_{b, k} (r[b, k] - rhat[b, k])^2               reduction "sum" (lava-dl's default)

no factor 1/2 (lava-dl's docstring writes one; its code, F.mse_loss with reduction "sum",
has none). The batch is summed, not averaged: the gradient grows with the batch size.
reduction "mean" divides by batch x classes instead (F.mse_loss's mean).

With a = 0 (this class's default) every step weighs the same: lava-dl's loss. With a > 0 a spike
at the start of the window counts 1 + a times as much as one at its end, so training asks the
right output neuron to lead early, where a decision from the spike counts so far (the live
classifier's) is taken: the weighted spike count of VT-SNN [vt-snn] (which decreases its
weights quadratically), here linear and never zero, so the last steps still count.
"""

import torch
import torch.nn.functional as F


def spike_rate(spikes, early_weight=0.0):
    """Weighted mean over time (module docstring): (batch, classes, time) -> (batch, classes)."""
    if not early_weight:
        return spikes.mean(dim=-1)
    steps = spikes.shape[-1]
    w = 1 + early_weight * (1 - torch.arange(steps, dtype=spikes.dtype, device=spikes.device)
                            / steps)  # fmt: skip
    return (spikes * w).sum(dim=-1) / w.sum()


class SpikeRate(torch.nn.Module):
    def __init__(self, true_rate=0.5, false_rate=0.1, reduction="sum", early_weight=0.0):
        super().__init__()
        if not (0 <= true_rate <= 1 and 0 <= false_rate <= 1):
            raise ValueError("rates must lie in [0, 1]")
        if not early_weight >= 0:
            raise ValueError("early_weight must be >= 0")
        if reduction not in ("sum", "mean"):
            raise ValueError("reduction must be 'sum' or 'mean'")
        self.true_rate, self.false_rate, self.reduction = true_rate, false_rate, reduction
        self.early_weight = float(early_weight)

    def target(self, labels, n_classes):
        """rhat (batch, classes)."""
        one_hot = F.one_hot(labels, n_classes).to(torch.get_default_dtype())
        return self.true_rate * one_hot + self.false_rate * (1 - one_hot)

    def forward(self, spikes, labels):
        rate = spike_rate(spikes, self.early_weight)
        target = self.target(labels, rate.shape[1]).to(rate)
        return F.mse_loss(rate, target, reduction=self.reduction)
