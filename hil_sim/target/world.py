"""The simulated hand's hardware, as described by the HIL world file (JSON, path in the
environment variable HIL_WORLD, written by hil_sim.link): the I2C bus with the TCA9548A and
the stretch sensors driven by a stretch trace, the fault schedule, the pseudo-terminal that
plays the UART. Portable: runs inside the MicroPython unix port and under CPython.
"""

import json
import os
import struct
import time

from hil_sim.devices.bendlabs import BendLabsOneAxis
from hil_sim.devices.bus import I2CBus
from hil_sim.devices.tca9548a import TCA9548A


def _true_us():
    """The host's monotonic clock in microseconds (not the simulated crystal)."""
    if hasattr(time, "true_us"):
        return time.true_us()  # the drifting time stand-in keeps the real clock here
    if hasattr(time, "monotonic_ns"):
        return time.monotonic_ns() // 1000
    return time.ticks_us()


class Trace:
    """Per-finger angle (deg) and stretch (mm) sampled at rate_hz, int16 x 64, interleaved
    finger-major per sample; linearly interpolated, held at the ends. Read from the file a
    block at a time into one buffer: a run of any length fits the unix port's heap (a
    600 s trace is 2 MB)."""

    BLOCK = 256  # samples per read

    def __init__(self, path, n_fingers, rate_hz):
        self.file = open(path, "rb")
        self.file.seek(0, 2)
        self.n_fingers = n_fingers
        self.rate_hz = rate_hz
        self.stride = 4 * n_fingers
        self.n_samples = self.file.tell() // self.stride
        self.block = bytearray(self.BLOCK * self.stride)
        self.first = -self.BLOCK  # sample index of block[0]; none read yet

    def _at(self, i, finger):
        if not self.first <= i < self.first + self.BLOCK:
            self.first = max(0, min(i - 1, self.n_samples - self.BLOCK))  # i - 1: i + 1 fits
            self.file.seek(self.first * self.stride)
            self.file.readinto(self.block)
        return struct.unpack_from("<hh", self.block, (i - self.first) * self.stride + 4 * finger)

    def at(self, finger, t):
        x = t * self.rate_hz
        if x <= 0:
            a, s = self._at(0, finger)
            return a / 64, s / 64
        i = int(x)
        if i >= self.n_samples - 1:
            a, s = self._at(self.n_samples - 1, finger)
            return a / 64, s / 64
        frac = x - i
        a0, s0 = self._at(i, finger)
        a1, s1 = self._at(i + 1, finger)
        return (a0 + (a1 - a0) * frac) / 64, (s0 + (s1 - s0) * frac) / 64


class World:
    def __init__(self, spec):
        self.spec = spec
        self.t0_us = spec["t0_us"]
        self.bus = I2CBus()
        self.mux = self.bus.attach(TCA9548A(spec["mux_address"]))
        sensors = spec["sensors"]
        self.trace = Trace(spec["trace"], len(sensors), spec["trace_rate_hz"])
        self.devices = []
        for i, s in enumerate(sensors):
            device = BendLabsOneAxis(
                s["address"],
                source=self._source(i),
                clock=self.now,
                noise_counts=s.get("noise_counts", 0),
                seed=s.get("seed", i + 1),
            )
            self.mux.channel(s["channel"]).attach(device)
            self.devices.append(device)
        self.nack = spec.get("faults", {}).get("nack", [])  # [sensor, t_start, t_end]
        self.stuck = list(spec.get("faults", {}).get("stuck", []))  # times the bus sticks
        self.slow = spec.get("faults", {}).get("slow_bus", [])  # [extra_us, t_start, t_end]
        self.uart_path = spec["uart"]
        self.scl_pin = spec.get("scl_pin", 22)
        self.unique_id = bytes.fromhex(spec.get("unique_id", "246f28000001"))

    def _source(self, finger):
        trace = self.trace
        return lambda t: trace.at(finger, t)

    def now(self):
        """Seconds since the world started, on the host's clock."""
        return (_true_us() - self.t0_us) / 1e6

    def apply_faults(self):
        """Bring the fault schedule up to now (called before every bus transaction)."""
        t = self.now()
        for sensor, start, end in self.nack:
            self.devices[sensor].nack = start <= t < end
        while self.stuck and t >= self.stuck[0]:
            self.stuck.pop(0)
            self.bus.stick()
        for extra_us, start, end in self.slow:
            if start <= t < end:  # a slow bus: this transfer holds the CPU extra_us longer
                until = _true_us() + extra_us
                while _true_us() < until:
                    pass


_world = None


def get():
    global _world
    if _world is None:
        with open(os.getenv("HIL_WORLD")) as f:
            _world = World(json.load(f))
    return _world
