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

The work is C (csrc/hand.c). push computes the samples' steps and keeps a copy of them;
run_until turns them into input currents (the float operations of currents.py, which
`_Source.currents` states in numpy; the tests check that both give the same float32
currents), applies them as held inputs and steps the neurons (the operations of
izhikevich.py). With `threads=2` (the default where two CPUs are free) a long run_until
splits the neurons into two halves, each with the currents of the sources that start in it,
on two threads; the spikes do not depend on it. The second thread exists as long as the
encoder does; after a run it waits for the next one, spinning for up to 0.3 ms before it
sleeps. An encoder is not safe to use from two Python threads at once.
"""

import math
import os
from dataclasses import dataclass

import numpy as np

from ..layout import ACCELERATION, FINGERTIP_RATE_HZ, RA, SA, SKIN_RATE_HZ, THERMO, Layout
from . import izhikevich
from .currents import DEFAULT_GAINS, ra_current, sa_current, thermo_current
from .izhikevich import _ffi, _lib


@dataclass
class Spikes:
    neuron: np.ndarray  # int32 neuron ids of the layout
    time_s: np.ndarray  # float64, start of the step the spike is recorded at
    step: np.ndarray  # int64 step index since the encoder's t0


_KIND = {SA: 0, RA: 1, THERMO: 2}  # csrc/hand.c's NH_SA, NH_RA, NH_THERMO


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


class _Source:
    """A source's slice of the layout: its channels, its neurons, how to compute their
    currents from a sample, and the previous sample its RA neurons need."""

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
        kind, column, gain = [], [], []
        for j, k in enumerate(neurons):
            n = layout.neurons[k]
            channel = layout.channels[n.channel]
            g = _gain(gains, channel, n.receptor)
            by_kind[n.receptor].append((j, position[n.channel], g))
            kind.append(_KIND[n.receptor])
            column.append(position[n.channel])
            gain.append(g)
        # per neuron, for the C encoder: receptor, input column, gain
        self.kind = np.array(kind, dtype=np.int32)
        self.column = np.array(column, dtype=np.int32)
        self.gain = np.array(gain, dtype=np.float64)
        # (output columns, input columns, gains) per receptor type, for vector arithmetic
        self.sa, self.ra, self.thermo = (
            tuple(np.array(x) for x in zip(*by_kind[r])) if by_kind[r] else None
            for r in (SA, RA, THERMO)
        )
        self.gains = gains
        self.previous = None

    def currents(self, times_s, values):
        """(n, n_neurons) float32 input currents of samples (n, n_channels): the numpy
        statement of what the C encoder computes (float64, then rounded to float32)."""
        out = np.empty((len(values), self.n_neurons), dtype=np.float64)
        if self.sa is not None:
            out[:, self.sa[0]] = sa_current(values[:, self.sa[1]], self.sa[2])
        if self.ra is not None:
            rates, self.previous = ra_current(
                times_s, values, 1.0, self.previous, self.min_interval_s
            )
            out[:, self.ra[0]] = self.ra[2] * rates[:, self.ra[1]]
        if self.thermo is not None:
            out[:, self.thermo[0]] = thermo_current(values[:, self.thermo[1]], self.gains)
        return out.astype(np.float32)


# A run uses two threads from this many steps x vectors of 8 neurons on (the paper's hand:
# 13 vectors, so runs of 77 steps and more): below it, handing half the work to the other
# thread costs about what it saves.
TWO_THREADS_MIN = 1000


_NDARRAY = np.ndarray
_F64 = np.dtype(np.float64)
_from_buffer = _ffi.from_buffer
# the C types, looked up once (from_buffer with a type is faster than with its name)
_DOUBLES, _INT32S, _INT64S = (_ffi.typeof(t) for t in ("double[]", "int32_t[]", "int64_t[]"))


def _as_times(times_s):
    """times_s as a one-dimensional float64 array (a scalar: one sample)."""
    times_s = np.asarray(times_s, dtype=np.float64)
    if times_s.ndim == 0:
        return times_s.reshape(1)
    if times_s.ndim != 1:
        raise ValueError("times_s must be one-dimensional, got shape %s" % (times_s.shape,))
    return times_s


_one_thread = False


def use_one_thread():
    """From now on, encoders of this process default to one thread (for a worker process of
    a pool that already runs one process per CPU: two threads each would oversubscribe)."""
    global _one_thread
    _one_thread = True


def default_threads():
    """2 where this process may run on two or more CPUs, else 1 (1 after use_one_thread)."""
    if _one_thread:
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return 2 if cpus >= 2 else 1


class HandEncoder:
    """Streaming encoder of the layout's host-side neurons (see the module docstring).

    sources: "fingertip" (values (n, 3 x fingertips) in N, sensor-major Fx Fy Fz) and each
    skin cell "cellN" (values (n, 8): 3 forces N, 3 accelerations g, 2 temperatures C).
    threads: 1 or 2 (None: `default_threads()`), the most a run_until uses.
    """

    def __init__(self, layout=None, gains=DEFAULT_GAINS, dt_ms=1.0, t0_s=0.0, threads=None):
        self.layout = layout if layout is not None else Layout()
        self.gains = gains
        self.dt_ms = dt_ms
        self.t0_s = t0_s
        self.threads = default_threads() if threads is None else int(threads)
        if self.threads not in (1, 2):
            raise ValueError("threads must be 1 or 2, got %r" % (threads,))
        self.population = izhikevich.Population(self.population_params())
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
        self._index = {name: k for k, name in enumerate(self.sources)}
        self._widths = [len(src.channel_ids) for src in self.sources.values()]
        self._threads_used = _ffi.new("int32_t *", 0)
        self._c = self._new_core()

    def _new_core(self):
        """The C encoder (csrc/hand.c), bound to self.population's arrays."""
        pop = self.population
        h, hk004, k1, decay, gain = izhikevich.step_constants(
            self.dt_ms, pop.padded("a"), pop.padded("b")
        )
        srcs = list(self.sources.values())
        arrays = {
            "first": np.array([s.first_neuron for s in srcs], dtype=np.int32),
            "count": np.array([s.n_neurons for s in srcs], dtype=np.int32),
            "channels": np.array([len(s.channel_ids) for s in srcs], dtype=np.int32),
            "min_interval": np.array([s.min_interval_s for s in srcs], dtype=np.float64),
            "kind": np.concatenate([s.kind for s in srcs] + [np.zeros(0, np.int32)]),
            "column": np.concatenate([s.column for s in srcs] + [np.zeros(0, np.int32)]),
            "gain": np.concatenate([s.gain for s in srcs] + [np.zeros(0)]),
        }
        ctypes = {"int32": "int32_t[]", "float64": "double[]", "float32": "float[]"}
        ptr = {k: _ffi.from_buffer(ctypes[str(a.dtype)], a) for k, a in arrays.items()}
        # the C encoder copies `arrays`, and keeps pointers to these: they live with self
        self._constants = (pop, decay, gain)
        state = [_ffi.from_buffer("float[]", pop.padded(k)) for k in ("v", "u", "current")]
        params = [_ffi.from_buffer("float[]", a) for a in (decay, gain)]
        params += [_ffi.from_buffer("float[]", pop.padded(k)) for k in ("c", "d", "v_peak")]
        sigma = self.gains.t_max_c - self.gains.t_a_c
        core = _lib.nh_hand_new(
            pop.n_padded, len(srcs), ptr["first"], ptr["count"], ptr["channels"],
            ptr["min_interval"], ptr["kind"], ptr["column"], ptr["gain"], *state, *params,
            float(h), float(hk004), float(k1), float(self.t0_s), float(self.dt_ms),
            float(self.gains.t_max_c), float(sigma**2), float(self.gains.i_max),
            TWO_THREADS_MIN,
        )  # fmt: skip
        if core == _ffi.NULL:
            raise MemoryError("cannot allocate the hand encoder")
        core = _ffi.gc(core, _lib.nh_hand_free)
        if self.threads == 2 and _lib.nh_hand_start_worker(core) != 0:
            self.threads = 1  # no thread could be started
        return core

    def population_params(self):
        """IzhikevichParams of each neuron: SA, RA, and RA for the thermoreceptors."""
        params = {SA: izhikevich.SA, RA: izhikevich.RA, THERMO: izhikevich.RA}
        return [params[n.receptor] for n in self.layout.neurons]

    def push(self, source, times_s, values):
        """Samples of one source: times_s (n,) seconds, increasing; values (n, channels)."""
        index = self._index.get(source)
        if index is None:
            raise ValueError("unknown source %r (known: %s)" % (source, ", ".join(self.sources)))
        # the common case (float64 arrays of the right shape) takes few Python operations
        if type(times_s) is not _NDARRAY or times_s.dtype is not _F64 or times_s.ndim != 1:
            times_s = _as_times(times_s)
        if type(values) is not _NDARRAY or values.dtype is not _F64:
            values = np.asarray(values, dtype=np.float64)
        n = len(times_s)
        if values.shape != (n, self._widths[index]):
            values = values.reshape(n, values.size // max(n, 1))
            if n and values.shape[1] != self._widths[index]:
                raise ValueError(
                    "%s sends %d values per sample, got %d"
                    % (source, self._widths[index], values.shape[1])
                )
        if not n:
            return
        try:
            times_p, values_p = _from_buffer(_DOUBLES, times_s), _from_buffer(_DOUBLES, values)
        except ValueError:  # not C-contiguous
            times_p = _from_buffer(_DOUBLES, np.ascontiguousarray(times_s))
            values_p = _from_buffer(_DOUBLES, np.ascontiguousarray(values))
        late = _lib.nh_hand_push(self._c, index, n, times_p, values_p, self.step)
        if late:
            if late < 0:
                raise MemoryError("cannot keep the samples of %s" % source)
            self.late_samples += late

    def run_until(self, t_s):
        """Run the steps that start before t_s; returns their Spikes."""
        if self.population is not self._constants[0]:
            raise RuntimeError("HandEncoder.population cannot be replaced")
        end = math.ceil((t_s - self.t0_s) * 1000.0 / self.dt_ms - 1e-9)
        n_steps = end - self.step if end > self.step else 0
        count = _lib.nh_hand_run(self._c, self.step, n_steps, self.threads, self._threads_used)
        if count < 0:
            raise MemoryError("out of memory for the spikes of the hand encoder")
        neuron = np.empty(count, dtype=np.int32)
        step = np.empty(count, dtype=np.int64)
        time_s = np.empty(count, dtype=np.float64)
        if count:
            _lib.nh_hand_take(
                self._c, _from_buffer(_INT32S, neuron), _from_buffer(_INT64S, step),
                _from_buffer(_DOUBLES, time_s),
            )  # fmt: skip
        self.step += n_steps
        return Spikes(neuron, time_s, step)

    @property
    def threads_used(self):
        """Threads the last run_until used (1 or 2)."""
        return int(self._threads_used[0])

    def _c_currents(self, source, times_s, values):
        """(n, neurons of the source) float32 currents of samples, computed by the C code
        that run_until uses, without queueing them; the source's previous sample moves on.
        For the tests, against the numpy statement `self.sources[source].currents`, on an
        encoder without samples waiting for a run."""
        index = self._index[source]
        times_s = np.ascontiguousarray(times_s, dtype=np.float64)
        values = np.ascontiguousarray(values, dtype=np.float64).reshape(len(times_s), -1)
        if values.shape[1] != self._widths[index]:
            raise ValueError("%s sends %d values per sample" % (source, self._widths[index]))
        out = np.empty((len(times_s), self.sources[source].n_neurons), dtype=np.float32)
        _lib.nh_hand_currents(
            self._c, index, len(times_s), _ffi.from_buffer("double[]", times_s),
            _ffi.from_buffer("double[]", values), _ffi.from_buffer("float[]", out),
        )  # fmt: skip
        return out


def encode_trial(streams, duration_s, layout=None, gains=DEFAULT_GAINS, dt_ms=1.0, t0_s=0.0):
    """Batch entry point: {source: (times_s, values)} of a whole trial -> Spikes of the steps
    in [t0_s, t0_s + duration_s)."""
    encoder = HandEncoder(layout, gains, dt_ms, t0_s)
    for source, (times_s, values) in streams.items():
        encoder.push(source, times_s, values)
    return encoder.run_until(t0_s + duration_s)
