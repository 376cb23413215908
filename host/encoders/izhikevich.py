"""Izhikevich (2003) neurons: the SA and RA receptor models of the host, in C and in numpy.

    dv/dt = 0.04 v^2 + 5 v + 140 - u + I        (v in mV, t in ms, I in mV/ms)
    du/dt = a (b v - u)
    if v >= v_peak:  v <- c,  u <- u + d

Integration, as in Izhikevich's own code (2003), for each step of dt ms (1 ms by default):
  1. the neurons whose v reached v_peak during the previous step fire now: the spike is
     recorded at this step, v <- c, u <- u + d;
  2. two Euler half-steps of h = dt/2 for v:  v <- v + h (0.04 v^2 + 5 v + 140 - u + I),
     twice, with the same u;
  3. one Euler step of u with the new v:  u <- u + dt a (b v - u).
v is not clamped (it may overshoot v_peak before the reset). The input I of a step is the
current held from the latest sample at or before the step's start: nothing is interpolated.

The arithmetic is float32, arranged to take few operations (the kernel's cost is its
operation count), in exactly this form in both implementations:
    u <- u + (d if fired else 0)                 the vector kernels add d under the spike mask
    hw = h ((I + 140) - u)                       once per step
    v <- (h0.04 v + k1) v + hw                   each half step; h0.04 = h x 0.04, k1 = 1 + h x 5
    u <- (1 - dt a) u + (dt a b) v
with the products and sums of constants rounded to float32 once. The half step is the
textbook v + h (0.04 v^2 + 5 v + 140 - u + I) with v folded into the linear term, which saves
one of its five operations; it rounds differently from the textbook order, so a spike can
move by a step where a crossing of v_peak is close (the rates of currents.py's table moved by
up to 4 spikes/s when this form replaced v + ((h0.04 v + h5) v + hw)). The C extension
(csrc/receptors.c, which the hand encoder runs too) and `simulate_reference` give the same
spikes bit for bit. Neurons start at rest (the stable fixed point of their initial held
current, I = 0 unless a bias is given), so nothing fires before an input arrives.

Parameters from the paper's Table (docs/references.md [paper]): SA a 0.02, b 0.2, c -65, d 8;
RA a 0.02, b 0.25, c -55, d 4; both v_peak 30 mV.
"""

from dataclasses import dataclass

import numpy as np

from .. import _receptors

_ffi, _lib = _receptors.ffi, _receptors.lib


@dataclass(frozen=True)
class IzhikevichParams:
    a: float
    b: float
    c: float
    d: float
    v_peak: float = 30.0

    def resting_state(self, current=0.0):
        """(v, u) of the stable fixed point at a constant I: 0.04 v^2 + (5 - b) v + 140 + I
        = 0 (it exists below the saddle-node current (5 - b)^2 / 0.16 - 140: 4 mV/ms for SA)."""
        p = 5.0 - self.b
        discriminant = p * p - 4 * 0.04 * (140 + current)
        if discriminant < 0:
            raise ValueError("no resting state: %g mV/ms makes the neuron fire" % current)
        v = (-p - np.sqrt(discriminant)) / (2 * 0.04)
        return float(v), float(self.b * v)


SA = IzhikevichParams(a=0.02, b=0.2, c=-65.0, d=8.0)
RA = IzhikevichParams(a=0.02, b=0.25, c=-55.0, d=4.0)
SA_RHEOBASE = 3.8  # mV/ms: SA fires repetitively above it, on the 1 ms grid (tested)


_LANES = 8  # the C kernel runs 8 neurons per vector instruction


class Population:
    """Per-neuron parameters and state of n neurons (float32 arrays of length n).

    currents: each neuron's initial held input (mV/ms; 0 if None), which it starts at rest
    under. The arrays are views into buffers padded to a multiple of 8 neurons, which the C
    kernel runs whole: the padding neurons get no input, rest, and never fire.
    """

    def __init__(self, params, currents=None):
        params = list(params)
        self.n = len(params)
        padded = params + [SA] * (-self.n % _LANES)
        held = np.zeros(len(padded), dtype=np.float32)
        if currents is not None:
            held[: self.n] = currents
        self._buffers = {}
        for name in ("a", "b", "c", "d", "v_peak"):
            self._buffers[name] = np.array([getattr(p, name) for p in padded], dtype=np.float32)
        rest = [p.resting_state(float(i)) for p, i in zip(padded, held)]
        rest = np.array(rest, dtype=np.float32).reshape(-1, 2)
        self._buffers["v"] = rest[:, 0].copy()
        self._buffers["u"] = rest[:, 1].copy()
        self._buffers["current"] = held
        for name, buffer in self._buffers.items():
            setattr(self, name, buffer[: self.n])

    @property
    def n_padded(self):
        return len(self._buffers["v"])

    def padded(self, name):
        return self._buffers[name]

    def copy(self):
        other = Population.__new__(Population)
        other.n = self.n
        other._buffers = {k: b.copy() for k, b in self._buffers.items()}
        for name, buffer in other._buffers.items():
            setattr(other, name, buffer[: other.n])
        return other


def step_constants(dt_ms, a, b):
    """float32 constants of a step of dt_ms: (h, h 0.04, 1 + h 5, 1 - dt a, dt a b)."""
    dt = np.float32(dt_ms)
    h = np.float32(0.5) * dt
    dt_a = dt * np.asarray(a, dtype=np.float32)
    return (h, h * np.float32(0.04), np.float32(1.0) + h * np.float32(5.0),
            np.float32(1.0) - dt_a, dt_a * np.asarray(b, dtype=np.float32))  # fmt: skip


_C_TYPES = {np.dtype(t): _ffi.typeof(c + "[]") for t, c in
            ((np.float64, "double"), (np.float32, "float"), (np.int64, "int64_t"),
             (np.int32, "int32_t"), (np.uint8, "uint8_t"))}  # fmt: skip


def _ptr(array):
    """A C pointer of the array's own type into a contiguous numpy array, which keeps the
    array alive as long as the pointer is."""
    return _ffi.from_buffer(_C_TYPES[array.dtype], array)


class Kernel:
    """The C kernel (csrc/receptors.c) bound to a population, which it advances in place, and
    to a step of dt_ms: the constants and the C pointers are made once, for callers that run
    it often in short pieces (the streaming hand encoder)."""

    def __init__(self, population, dt_ms):
        self.population = pop = population
        h, hk004, k1, decay, gain = step_constants(dt_ms, pop.padded("a"), pop.padded("b"))
        self._n = n = pop.n_padded
        self._done = np.zeros(2, dtype=np.int64)  # steps, events done by the last call
        self._scratch = (np.empty(n // _LANES, dtype=np.uint8), np.empty(n, dtype=np.float32))
        self._head = [n] + [_ptr(pop.padded(k)) for k in ("v", "u", "current")]
        self._head += [_ptr(decay), _ptr(gain)]
        self._head += [_ptr(pop.padded(k)) for k in ("c", "d", "v_peak")]
        self._head += [float(h), float(hk004), float(k1)]
        self._tail = [_ptr(self._done[i : i + 1]) for i in (0, 1)]
        self._tail += [_ptr(self._scratch[0]), _ptr(self._scratch[1])]

    def run(self, n_steps, ev_step, ev_first, ev_count, ev_values):
        """Advance n_steps steps with held currents changed by events (csrc/receptors.c;
        ev_step relative to this call, sorted; int64, int32, int32 and float32 arrays).
        Returns (spike_step, spike_neuron) as int64 / int32 arrays, in step order."""
        n = self._n
        capacity = max(4 * n, min(n_steps * n, 1 << 20))
        steps_out, neurons_out = [], []
        step0, event0, value0 = 0, 0, 0
        while True:
            spike_step = np.empty(capacity, dtype=np.int64)
            spike_neuron = np.empty(capacity, dtype=np.int32)
            count = _lib.nh_izh_run(
                *self._head, n_steps - step0,
                _ptr(ev_step[event0:] - step0), _ptr(ev_first[event0:]),
                _ptr(ev_count[event0:]), _ptr(ev_values[value0:]),
                len(ev_step) - event0, _ptr(spike_step),
                _ptr(spike_neuron), capacity, *self._tail,
            )  # fmt: skip
            steps_out.append(spike_step[:count] + step0)
            neurons_out.append(spike_neuron[:count])
            used = int(self._done[1])
            value0 += int(ev_count[event0 : event0 + used].sum())
            event0 += used
            step0 += int(self._done[0])
            if step0 >= n_steps:
                break
        if len(steps_out) == 1:
            return steps_out[0], neurons_out[0]
        return np.concatenate(steps_out), np.concatenate(neurons_out)


def run_events(pop, dt_ms, n_steps, ev_step, ev_first, ev_count, ev_values):
    """Advance `pop` (in place) by n_steps steps with held currents changed by events (see
    csrc/receptors.c). Returns (spike_step, spike_neuron) as int64 / int32 arrays."""
    return Kernel(pop, dt_ms).run(
        n_steps, np.ascontiguousarray(ev_step, dtype=np.int64),
        np.ascontiguousarray(ev_first, dtype=np.int32),
        np.ascontiguousarray(ev_count, dtype=np.int32),
        np.ascontiguousarray(ev_values, dtype=np.float32),
    )  # fmt: skip


def simulate(currents, params, dt_ms=1.0, population=None):
    """Spikes of neurons driven by an array of input currents, with the C extension.

    currents: (T, N) array, mV/ms, row k the input of step k; params: one IzhikevichParams
    for all N neurons or a sequence of N; population: a Population to continue from (its
    state is advanced in place), or None to start at rest. Returns (steps, neurons): the
    step index and neuron of every spike, in step order (time = step x dt_ms).
    """
    currents = np.ascontiguousarray(currents, dtype=np.float32)
    n_steps, n = currents.shape
    pop = population if population is not None else Population(_expand(params, n))
    steps = np.arange(n_steps, dtype=np.int64)
    return run_events(
        pop, dt_ms, n_steps, steps, np.zeros(n_steps), np.full(n_steps, n), currents.ravel()
    )


def simulate_reference(currents, params, dt_ms=1.0, population=None):
    """The same as `simulate`, in plain numpy: the executable statement of the equations."""
    currents = np.asarray(currents, dtype=np.float32)
    n_steps, n = currents.shape
    pop = population if population is not None else Population(_expand(params, n))
    h, hk004, k1, decay, gain = step_constants(dt_ms, pop.a, pop.b)
    zero = np.float32(0.0)
    k140 = np.float32(140.0)
    v, u = pop.v.copy(), pop.u.copy()
    fired_steps, fired_neurons = [], []
    for k in range(n_steps):
        current = currents[k]
        fired = v >= pop.v_peak
        if fired.any():
            idx = np.flatnonzero(fired)
            fired_steps.append(np.full(idx.size, k, dtype=np.int64))
            fired_neurons.append(idx.astype(np.int32))
        v = np.where(fired, pop.c, v)
        u = u + np.where(fired, pop.d, zero)
        hw = h * ((current + k140) - u)
        v = (hk004 * v + k1) * v + hw
        v = (hk004 * v + k1) * v + hw
        u = decay * u + gain * v
    pop.v[:], pop.u[:] = v, u
    if n_steps:
        pop.current[:] = currents[-1]
    if not fired_steps:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32)
    return np.concatenate(fired_steps), np.concatenate(fired_neurons)


def _expand(params, n):
    if isinstance(params, IzhikevichParams):
        return [params] * n
    params = list(params)
    if len(params) != n:
        raise ValueError("%d neuron parameter sets for %d current columns" % (len(params), n))
    return params
