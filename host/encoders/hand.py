"""The hand's host-side encoder: fingertip and skin samples in, receptor spikes out.

Each source (the fingertip DAQ, each skin cell) delivers timestamped samples at its own
rate; every sample sets the input currents of its neurons (currents.py), which hold until
the source's next sample (no interpolation), and all neurons step together on one clock of
dt_ms (izhikevich.py). A sample at time t takes effect at the first step that starts at or
after t; samples of one source that fall on the same step take effect in push order (the
last one holds). Neuron ids and channel order are those of `neurohand.layout.Layout`.

Two entry points with identical spikes:
    streaming   enc = HandEncoder(); enc.push(source, times, values) as samples arrive;
                enc.run_until(t) -> spikes of the steps before t (state carries over)
    batch       encode_trial({source: (times, values)}, duration_s) for a whole trial
A sample that arrives for a step already run is applied at the next step and counted
(`late_samples`): run_until only as far as every source has delivered.

push computes the samples' steps and their input currents (currents.py, in C:
csrc/currents.c) and queues them;
run_until hands the queued samples that are due to the receptor kernel as events that set
the held inputs of their source's neurons, and steps the neurons (izhikevich.run_events,
csrc/receptors.c: the operations of izhikevich.py), the kernel every receptor neuron of
the host runs. Both C parts follow a numpy statement bit for bit (currents.py, and
izhikevich.simulate_reference), which the tests check.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..layout import ACCELERATION, FINGERTIP_RATE_HZ, RA, SA, SKIN_RATE_HZ, THERMO, Layout
from . import exp64, izhikevich
from .currents import DEFAULT_GAINS, ra_current, sa_current, thermo_current
from .izhikevich import _lib, _ptr


@dataclass
class Spikes:
    neuron: np.ndarray  # int32 neuron ids of the layout
    time_s: np.ndarray  # float64, start of the step the spike is recorded at
    step: np.ndarray  # int64 step index since the encoder's t0


def _bias(gains, channel, receptor):
    """The bias current of a receptor on a channel (currents.py): the SA neurons' only."""
    if receptor != SA:
        return 0.0
    return gains.sa_fingertip_bias if channel.group == "fingertip" else gains.sa_skin_bias


def _gain(gains, channel, receptor):
    """The gain of a receptor on a channel (currents.py documents them); 0 for the
    thermoreceptor, whose tuning curve has its own scale."""
    if receptor == THERMO:
        return 0.0
    if channel.quantity == ACCELERATION:
        return gains.ra_accel_per_g_per_s
    fingertip = channel.group == "fingertip"
    if receptor == SA:
        return gains.sa_fingertip_per_n if fingertip else gains.sa_skin_per_n
    return gains.ra_fingertip_per_n_per_s if fingertip else gains.ra_skin_per_n_per_s


_KIND = {SA: _lib.NH_SA, RA: _lib.NH_RA, THERMO: _lib.NH_THERMO}  # csrc/receptors.h
_EXP_CONSTANTS = np.array(
    [exp64.INV_LN2, exp64.LN2_HI, exp64.LN2_LO, exp64.LOW, exp64.HIGH, *exp64.COEFFICIENTS]
)


class _Source:
    """A source's slice of the layout: its channels, its neurons, how to compute their
    currents from a sample, and the previous sample its RA neurons need.

    `currents` is the numpy statement of the currents and `c_currents` computes the same
    float32 values in C (csrc/currents.c), one call per push; each keeps its own previous
    sample, so a source uses one of them (the encoder: c_currents; the tests compare both)."""

    def __init__(self, layout, channel_ids, gains, rate_hz):
        self.channel_ids = np.asarray(channel_ids)
        self.min_interval_s = 1.0 / rate_hz
        wanted = set(channel_ids)
        neurons = [k for k, n in enumerate(layout.neurons) if n.channel in wanted]
        self.first_neuron = neurons[0]
        self.n_neurons = len(neurons)
        if neurons != list(range(neurons[0], neurons[0] + len(neurons))):
            raise ValueError("a source's neurons must be consecutive in the layout")
        position = {c: i for i, c in enumerate(channel_ids)}
        by_kind = {SA: [], RA: [], THERMO: []}
        kind, column, gain, bias = [], [], [], []
        for j, k in enumerate(neurons):
            n = layout.neurons[k]
            channel = layout.channels[n.channel]
            g, b = _gain(gains, channel, n.receptor), _bias(gains, channel, n.receptor)
            by_kind[n.receptor].append((j, position[n.channel], g, b))
            kind.append(_KIND[n.receptor])
            column.append(position[n.channel])
            gain.append(g)
            bias.append(b)
        # (output columns, input columns, gains, biases) per receptor type, for vector arithmetic
        self.sa, self.ra, self.thermo = (
            tuple(np.array(x) for x in zip(*by_kind[r])) if by_kind[r] else None
            for r in (SA, RA, THERMO)
        )
        self.gains = gains
        self.previous = None
        # the C path's per-neuron receptor, input column, gain and bias, and its previous sample
        self._c = {
            "kind": np.array(kind, dtype=np.int32), "column": np.array(column, dtype=np.int32),
            "gain": np.array(gain, dtype=np.float64), "bias": np.array(bias, dtype=np.float64),
            "previous": np.zeros(1 + len(channel_ids)), "has_previous": np.zeros(1, np.int32),
        }  # fmt: skip
        self._c_args = [_ptr(self._c[k]) for k in ("kind", "column", "gain", "bias")]
        self._c_args += [self.min_interval_s, gains.t_max_c, (gains.t_max_c - gains.t_a_c) ** 2,
                         gains.i_max, _ptr(_EXP_CONSTANTS), exp64.DEGREE,
                         _ptr(self._c["previous"]), _ptr(self._c["has_previous"])]  # fmt: skip

    def currents(self, times_s, values):
        """(n, n_neurons) float32 input currents of samples (n, n_channels), computed in
        float64 and rounded once; the RA neurons' previous sample moves on."""
        out = np.empty((len(values), self.n_neurons), dtype=np.float64)
        if self.sa is not None:
            out[:, self.sa[0]] = sa_current(values[:, self.sa[1]], self.sa[2], self.sa[3])
        if self.ra is not None:
            rates, self.previous = ra_current(
                times_s, values, 1.0, self.previous, self.min_interval_s
            )
            out[:, self.ra[0]] = self.ra[2] * rates[:, self.ra[1]]
        if self.thermo is not None:
            out[:, self.thermo[0]] = thermo_current(values[:, self.thermo[1]], self.gains)
        return out.astype(np.float32)

    def c_currents(self, times_s, values):
        """The same currents by csrc/currents.c: times_s (n,) and values (n, n_channels),
        C-contiguous float64."""
        out = np.empty((len(times_s), self.n_neurons), dtype=np.float32)
        _lib.nh_currents(len(times_s), _ptr(times_s), _ptr(values), len(self.channel_ids),
                         self.n_neurons, *self._c_args, _ptr(out))  # fmt: skip
        return out


_NDARRAY = np.ndarray
_F64 = np.dtype(np.float64)


def _as_times(times_s):
    """times_s as a one-dimensional float64 array (a scalar: one sample)."""
    times_s = np.asarray(times_s, dtype=np.float64)
    if times_s.ndim == 0:
        return times_s.reshape(1)
    if times_s.ndim != 1:
        raise ValueError("times_s must be one-dimensional, got shape %s" % (times_s.shape,))
    return times_s


class HandEncoder:
    """Streaming encoder of the layout's host-side neurons (see the module docstring).

    sources: "fingertip" (values (n, 3 x fingertips) in N, sensor-major Fx Fy Fz) and each
    skin cell "cellN" (values (n, 8): 3 forces N, 3 accelerations g, 2 temperatures C).
    population: the neurons' state (izhikevich.Population), advanced by run_until.
    """

    def __init__(self, layout=None, gains=DEFAULT_GAINS, dt_ms=1.0, t0_s=0.0):
        self.layout = layout if layout is not None else Layout()
        self.gains = gains
        self.dt_ms = dt_ms
        self.t0_s = t0_s
        population = izhikevich.Population(self.population_params(), self.bias_currents())
        self._kernel = izhikevich.Kernel(population, dt_ms)
        self.sources = {}
        fingertip = self.layout.group_channels("fingertip")
        if fingertip:
            self.sources["fingertip"] = _Source(self.layout, fingertip, gains, FINGERTIP_RATE_HZ)
        for cell in self.layout.skin_cell_ids:
            name = "cell%d" % cell
            ids = [i for i, c in enumerate(self.layout.channels) if c.sensor == name]
            self.sources[name] = _Source(self.layout, ids, gains, SKIN_RATE_HZ)
        self.step = 0  # steps run so far
        self.late_samples = 0
        self._widths = {name: len(src.channel_ids) for name, src in self.sources.items()}
        # the samples not yet applied, in push order: (steps, first neuron, currents)
        self._queued = []

    @property
    def population(self):
        """The neurons' state (izhikevich.Population), advanced by run_until."""
        return self._kernel.population

    def population_params(self):
        """IzhikevichParams of each neuron: SA, RA, and RA for the thermoreceptors."""
        params = {SA: izhikevich.SA, RA: izhikevich.RA, THERMO: izhikevich.RA}
        return [params[n.receptor] for n in self.layout.neurons]

    def bias_currents(self):
        """Each neuron's bias current (mV/ms), which it holds before its first sample."""
        return [_bias(self.gains, self.layout.channels[n.channel], n.receptor)
                for n in self.layout.neurons]  # fmt: skip

    def push(self, source, times_s, values):
        """Samples of one source: times_s (n,) seconds, increasing; values (n, channels)."""
        width = self._widths.get(source)
        if width is None:
            raise ValueError("unknown source %r (known: %s)" % (source, ", ".join(self.sources)))
        if type(times_s) is not _NDARRAY or times_s.dtype is not _F64 or times_s.ndim != 1:
            times_s = _as_times(times_s)
        values = np.asarray(values, dtype=np.float64)
        n = len(times_s)
        if values.shape != (n, width):
            values = values.reshape(n, values.size // max(n, 1))
            if n and values.shape[1] != width:
                raise ValueError(
                    "%s sends %d values per sample, got %d" % (source, width, values.shape[1])
                )
        if not n:
            return
        if not (values.flags.c_contiguous and times_s.flags.c_contiguous):
            times_s, values = np.ascontiguousarray(times_s), np.ascontiguousarray(values)
        steps = np.empty(n, dtype=np.int64)
        self.late_samples += _lib.nh_sample_steps(
            n, _ptr(times_s), self.t0_s, self.dt_ms, self.step, _ptr(steps)
        )
        src = self.sources[source]
        self._queued.append((steps, src.first_neuron, src.c_currents(times_s, values)))

    def run_until(self, t_s):
        """Run the steps that start before t_s; returns their Spikes."""
        end = math.ceil((t_s - self.t0_s) * 1000.0 / self.dt_ms - 1e-9)
        n_steps = end - self.step if end > self.step else 0
        step, neuron = self._kernel.run(n_steps, *self._take_due(self.step + n_steps))
        step += self.step
        self.step += n_steps
        return Spikes(neuron, self.t0_s + (step * float(self.dt_ms)) * 1e-3, step)

    def _take_due(self, end):
        """The queued samples due before step `end`, taken off the queue, as the kernel's
        events (steps relative to self.step) in step order, samples of one step in push
        order; those due later stay queued."""
        due, kept = [], []
        for steps, first, currents in self._queued:
            if steps.max() >= end:  # some wait for a later run
                later = steps >= end
                kept.append((steps[later], first, currents[later]))
                steps, currents = steps[~later], currents[~later]
            if len(steps):
                due.append((steps, first, currents))
        self._queued = kept
        if not due:
            return _NO_EVENTS
        lengths = [len(d[0]) for d in due]
        steps = np.concatenate([d[0] for d in due]) - self.step
        first = np.repeat(np.array([d[1] for d in due], np.int32), lengths)
        count = np.repeat(np.array([d[2].shape[1] for d in due], np.int32), lengths)
        values = np.concatenate([d[2].ravel() for d in due])
        if len(due) > 1 or (np.diff(steps) < 0).any():
            order = np.argsort(steps, kind="stable")  # keeps the push order within a step
            starts = (np.cumsum(count) - count)[order]
            steps, first, count = steps[order], first[order], count[order]
            within = np.arange(len(values)) - np.repeat(np.cumsum(count) - count, count)
            values = values[np.repeat(starts, count) + within]
        return steps, first, count, values


_NO_EVENTS = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.int32),
              np.zeros(0, np.float32))  # fmt: skip


def encode_trial(streams, duration_s, layout=None, gains=DEFAULT_GAINS, dt_ms=1.0, t0_s=0.0):
    """Batch entry point: {source: (times_s, values)} of a whole trial -> Spikes of the steps
    in [t0_s, t0_s + duration_s)."""
    encoder = HandEncoder(layout, gains, dt_ms, t0_s)
    for source, (times_s, values) in streams.items():
        encoder.push(source, times_s, values)
    return encoder.run_until(t0_s + duration_s)
