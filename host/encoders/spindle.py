"""The ESP32's muscle-spindle encoder on the host, for recorded or simulated stretch.

On the hand the ESP32 encodes stretch into Ia and II spikes itself; a dataset holds the raw
stretch, so training and plotting need the same encoder on the host. This runs the
firmware's own module (firmware/spindle.py: the Prochazka-type rate model in fixed point and
its time-rescaling Poisson draw) under CPython, with the firmware's default parameters
(firmware/config.py SPINDLE): one definition of the model, on both sides.
"""

import importlib.util
import random
from array import array

import numpy as np

from shared_protocol import compat

from ..board.firmware_bundle import FIRMWARE

_TICK_US = 1000


def _load_firmware_module(name):
    compat.install()  # what MicroPython has built in
    spec = importlib.util.spec_from_file_location("neurohand_firmware_" + name,
                                                  FIRMWARE / (name + ".py"))  # fmt: skip
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_spindle = _load_firmware_module("spindle")


DEFAULT_PARAMS = dict(_load_firmware_module("config").SPINDLE)


class _Sink:
    def __init__(self):
        self.neuron, self.tick = [], []

    def add_spikes(self, neurons, ticks, n):
        self.neuron.extend(neurons[:n])
        self.tick.extend(ticks[:n])


def encode_stretch(times_s, lengths, params=None, seed=0):
    """Ia (neuron 2 i) and II (2 i + 1) spikes of sensors whose normalised lengths L
    (0 rest, 1 full flexion; (n, sensors)) were sampled at times_s (n,). Each sample's rates
    hold until the next sample, as on the device. Returns (neuron, time_s) arrays."""
    times_s = np.asarray(times_s, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    if len(times_s) < 2:
        return np.zeros(0, dtype=np.int32), np.zeros(0)
    period_us = int(round(np.median(np.diff(times_s)) * 1e6))
    state = random.getstate()
    random.seed(seed)  # before the encoder exists: its constructor draws its first intervals
    try:
        encoder = _spindle.SpindleEncoder(lengths.shape[1], params or DEFAULT_PARAMS, period_us)
        sink = _Sink()
        q12 = np.round(lengths * 4096).astype(int).tolist()
        present = bytearray([1] * lengths.shape[1])
        start_us = times_s[0] * 1e6
        slot = array("i", [0, 0, _TICK_US, period_us])  # as the firmware's Schedule.slot
        for k, row in enumerate(q12):
            encoder.update(row, present)
            elapsed = int(round(times_s[k] * 1e6 - start_us))
            slot[0], slot[1] = divmod(elapsed, _TICK_US)
            encoder.emit(slot, sink)
    finally:
        random.setstate(state)
    neuron = np.array(sink.neuron, dtype=np.int32)
    time_s = times_s[0] + np.array(sink.tick, dtype=np.float64) * _TICK_US * 1e-6
    order = np.argsort(time_s, kind="stable")
    return neuron[order], time_s[order]
