"""The ESP32's muscle-spindle encoder on the host, for recorded or simulated stretch.

On the hand the ESP32 encodes stretch into Ia and II spikes itself; a dataset holds the raw
stretch, so training and plotting need the same encoder on the host. This runs the
firmware's own module (firmware/spindle.py: the Prochazka-type rate model in fixed point and
its time-rescaling Poisson draw) under CPython, with the firmware's default parameters
(firmware/config.py SPINDLE): one definition of the model, on both sides.

A SPIKES frame holds at most one spike per neuron per tick (firmware/config.py TICK_US), and
the device merges a neuron's further spikes in the same tick into the first
(firmware/windows.py, counted in spikes_dropped). At the II rates of a flexed finger that is
5-10 % of the spikes, so the host keeps the same rule: the spindles a model is trained on are
the ones the hand sends.
"""

import importlib.util
import random
from array import array

import numpy as np

from shared_protocol import compat

from ..board.firmware_bundle import FIRMWARE


def _load_firmware_module(name):
    compat.install()  # what MicroPython has built in
    spec = importlib.util.spec_from_file_location("neurohand_firmware_" + name,
                                                  FIRMWARE / (name + ".py"))  # fmt: skip
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_spindle = _load_firmware_module("spindle")


_config = _load_firmware_module("config")
DEFAULT_PARAMS = dict(_config.SPINDLE)
TICK_US = _config.TICK_US


class _Sink:
    def __init__(self):
        self.neuron, self.tick = [], []

    def add_spikes(self, neurons, ticks, n):
        self.neuron.extend(neurons[:n])
        self.tick.extend(ticks[:n])


def encode_stretch(times_s, lengths, params=None, seed=0):
    """Ia (neuron 2 i) and II (2 i + 1) spikes of sensors whose normalised lengths L
    (0 rest, 1 full flexion; (n, sensors)) were sampled at times_s (n,). Each sample's rates
    hold until the next sample, as on the device, and a neuron keeps one spike per tick, as in
    the device's frames. Returns (neuron, time_s) arrays, in time order."""
    times_s = np.asarray(times_s, dtype=np.float64)
    neuron, tick = _one_spike_per_tick(*emitted_spikes(times_s, lengths, params, seed))
    start_s = times_s[0] if len(times_s) else 0.0
    return neuron.astype(np.int32), start_s + tick * (TICK_US * 1e-6)


def emitted_spikes(times_s, lengths, params=None, seed=0):
    """The encoder's spikes as it emits them, before the frames' one-per-tick rule: (neuron,
    tick) arrays, ticks of TICK_US from times_s[0], in time order per neuron."""
    times_s = np.asarray(times_s, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    if len(times_s) < 2:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    period_us = int(round(np.median(np.diff(times_s)) * 1e6))
    state = random.getstate()
    random.seed(seed)  # before the encoder exists: its constructor draws its first intervals
    try:
        encoder = _spindle.SpindleEncoder(lengths.shape[1], params or DEFAULT_PARAMS, period_us)
        sink = _Sink()
        q12 = np.round(lengths * 4096).astype(int).tolist()
        present = bytearray([1] * lengths.shape[1])
        start_us = times_s[0] * 1e6
        slot = array("i", [0, 0, TICK_US, period_us])  # as the firmware's Schedule.slot
        for k, row in enumerate(q12):
            encoder.update(row, present)
            elapsed = int(round(times_s[k] * 1e6 - start_us))
            slot[0], slot[1] = divmod(elapsed, TICK_US)
            encoder.emit(slot, sink)
    finally:
        random.setstate(state)
    return np.array(sink.neuron, dtype=np.int64), np.array(sink.tick, dtype=np.int64)


def _one_spike_per_tick(neuron, tick):
    """The (neuron, tick) pairs once each, ordered by tick, then neuron."""
    if len(neuron) == 0:
        return neuron, tick.astype(np.float64)
    n_neurons = int(neuron.max()) + 1
    key = np.unique(tick * n_neurons + neuron)
    return key % n_neurons, (key // n_neurons).astype(np.float64)
