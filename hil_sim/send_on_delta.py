"""Send-on-delta, the palm's skin cells' rule for when a sample becomes a packet: one
definition for the emulated cells (skin.py, live) and the simulated datasets (grasp.py,
material.py).

A cell sends its first sample, then a sample whose value moved by more than its threshold
(per channel, |x - x_last| > threshold) since the last sample it sent, or, failing that, the
first sample at least `heartbeat` after it. Values and thresholds come in one unit, times and
heartbeat in another, both the caller's: the emulated cells and the grasp world compare
packet counts on float seconds (skin.cell_rule), so they allow `slack` (1e-9 s) for the
rounding of a clock that is a sum of periods; the material world counts whole sample ticks.

    rule = SendOnDelta(thresholds, heartbeat)
    if rule.due(t, x): send(x); rule.sent(t, x)        # online, a sample at a time
    rule.indices(times, values)                        # the samples a recording sends

The tests check that both forms send the same samples.
"""

import numpy as np


class SendOnDelta:
    def __init__(self, thresholds, heartbeat, slack=0.0):
        self.thresholds = np.asarray(thresholds, dtype=np.float64)
        self.heartbeat = heartbeat
        self.slack = slack
        self.last_values = None  # of the last sample sent
        self.last_t = None

    def due(self, t, values):
        """Whether a sample (values at time t) is sent."""
        if self.last_values is None or t - self.last_t >= self.heartbeat - self.slack:
            return True
        return bool(np.any(np.abs(values - self.last_values) > self.thresholds))

    def sent(self, t, values):
        """A sample was sent: the next ones compare with it."""
        self.last_t, self.last_values = t, values

    def indices(self, times, values):
        """int64 indices of the samples (times (n,), values (n, channels)) the cell sends,
        from a fresh start: due() and sent() in turn, over Python lists, which is several
        times faster than numpy on rows of 8 values (a dataset has millions)."""
        if not len(times):
            return np.zeros(0, dtype=np.int64)
        limit = self.thresholds.tolist()
        rows, times = np.asarray(values).tolist(), np.asarray(times).tolist()
        wait = self.heartbeat - self.slack
        sent = [0]
        last, last_t = rows[0], times[0]
        for n in range(1, len(times)):
            row = rows[n]
            if times[n] - last_t >= wait or any(
                abs(a - b) > m for a, b, m in zip(row, last, limit)
            ):
                sent.append(n)
                last, last_t = row, times[n]
        return np.array(sent, dtype=np.int64)
