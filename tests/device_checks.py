"""Checks of the whole firmware Device on the simulated board, in the MicroPython unix port
(run by neurohand.bench.firmware.run_on_board; the assertions are in test_firmware.py).

    micropython device_checks.py NAME [ARGS]
"""

import gc
import json
import sys
import time

import micropython_firmware as bench

from shared_protocol.constants import (
    ACK_BAD_ARGUMENT,
    ACK_OK,
    CMD_ENCODER_PARAM,
    CMD_SAMPLE_RATE,
    ENCODER_PARAM_NAMES,
    ENCODER_PARAM_RANGES,
)


def commands():
    """The ACKs of sample-rate and encoder-parameter commands at and beyond their limits."""
    device, _ = bench.build(150_000, bench.NullLink())
    top = device.max_rate_mhz
    rates = [999, 1_000, 150_000, top, top + 1, 500_000]
    rate_acks = [device._obey(0, CMD_SAMPLE_RATE, (r,)) for r in rates]
    params = []
    for i, (low, high) in enumerate(ENCODER_PARAM_RANGES):
        for value in (low, high, low - 1, high + 1, float("nan")):
            params.append((i, str(value), device._obey(0, CMD_ENCODER_PARAM, (i, value))))
        device._obey(0, CMD_ENCODER_PARAM, (i, (low + high) / 2))
    return {
        "max_rate_mhz": top,
        "bus_us": device.bus_us,
        "rates": rates,
        "rate_acks": rate_acks,
        "rate_after": device.schedule.rate_mhz,
        "params": params,
        "ok": ACK_OK,
        "bad": ACK_BAD_ARGUMENT,
        "unknown_param_ack": device._obey(0, CMD_ENCODER_PARAM, (len(ENCODER_PARAM_NAMES), 1.0)),
    }


class WildBus(bench.FakeI2C):
    """Stretch readings that jump between the int16 extremes: the largest lengths and
    velocities the encoder can be given."""

    def readfrom_into(self, addr, buf, stop=True):
        self.n += 1
        value = 32767 if (self.n >> 1) & 1 else -32768
        buf[0] = 0 if self.n & 1 else 3
        buf[1] = value & 0xFF
        buf[2] = (value >> 8) & 0xFF


def extremes(rate_mhz, samples, corner):
    """Heap bytes allocated over `samples` steps at `rate_mhz`, with every encoder parameter
    at the end of its range that `corner` names (high or low) and the wild bus."""
    device, _ = bench.build(rate_mhz, bench.NullLink())
    wild = WildBus()
    device.use_bus(wild)
    for i, (low, high) in enumerate(ENCODER_PARAM_RANGES):
        value = high if corner == "high" else low
        if ENCODER_PARAM_NAMES[i] == "rate_max_hz":
            value = high  # spikes to carry
        assert device._obey(0, CMD_ENCODER_PARAM, (i, value)) == ACK_OK
    for _ in range(200):
        device.step(1)
    gc.collect()
    gc.disable()
    before = gc.mem_alloc()
    for _ in range(samples):
        device.step(1)
    allocated = gc.mem_alloc() - before
    gc.enable()
    return {"heap_bytes": allocated, "samples": samples, "spikes": device.windows.spikes}


class SlowBus(bench.FakeI2C):
    """Every transfer takes extra_us: a board whose bus or driver is slower than this one."""

    def __init__(self, extra_us):
        super().__init__()
        self.extra_us = extra_us

    def _wait(self):
        until = time.ticks_add(time.ticks_us(), self.extra_us)
        while time.ticks_diff(until, time.ticks_us()) > 0:
            pass

    def writeto(self, addr, buf, stop=True):
        self._wait()
        return len(buf)

    def readfrom_into(self, addr, buf, stop=True):
        self._wait()
        super().readfrom_into(addr, buf, stop)


def measured_limit(extra_us):
    """The rate commands a device accepts after measuring its own (slowed) sample steps."""
    device, _ = bench.build(150_000, bench.NullLink())
    slow = SlowBus(extra_us)
    device.use_bus(slow)
    for _ in range(20):
        device.schedule.due_us = time.ticks_us()  # due now: each slot is one sample step
        device.timed_slot()
    device.roll_step_peak()
    rates = [100_000, 400_000]
    return {
        "step_recent_us": device.step_recent_us,
        "rates": rates,
        "acks": [device._obey(0, CMD_SAMPLE_RATE, (r,)) for r in rates],
        "ok": ACK_OK,
        "bad": ACK_BAD_ARGUMENT,
    }


def calibration():
    """load_calibration on a calibration.json of good and bad entries (in the run's folder)."""
    import app
    import config

    entries = {
        "thumb": [100, 1500],  # good
        "index": [0, 70000],  # beyond a raw reading
        "middle": [5, 5],  # no span
        "ring": "0,1280",  # not a pair
        "little": [1.5, 900],  # not ints
    }
    with open("calibration.json", "w") as f:
        json.dump(entries, f)
    loaded = app.load_calibration(config)
    with open("calibration.json", "w") as f:
        f.write("{broken")
    return {"loaded": loaded, "config": config.CALIBRATION, "broken": app.load_calibration(config)}


CHECKS = {
    "calibration": calibration,
    "measured_limit": lambda extra_us: measured_limit(int(extra_us)),
    "commands": commands,
    "extremes": lambda rate, samples, corner: extremes(int(rate), int(samples), corner),
}

if __name__ == "__main__":
    print(json.dumps(CHECKS[sys.argv[1]](*sys.argv[2:])))
