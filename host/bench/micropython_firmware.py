"""Runs under the MicroPython unix port: the firmware's sample step, timed and weighed.

Usage (with HIL_WORLD set and the firmware, hil_sim/target and the repository on MICROPYPATH):

    micropython micropython_firmware.py time N_SAMPLES RATE_MHZ
    micropython micropython_firmware.py digest N_SAMPLES RATE_MHZ

Builds the firmware's Device on the simulated board, then swaps its I2C bus for a fake one
that answers instantly and allocates nothing, so that what is timed is the firmware's own
work per sample step: five mux selects and sensor reads through the real drivers, the
spindle encoder, the spike windows, framing and the (discarded) serial write. The HIL's
debug spike log is off, as on a real hand. `time` prints one JSON line: microseconds per
step, heap growth after a collection, and bytes allocated per step with the collector off.
`digest` prints the SHA-256 of every byte the device writes over N steps (the world's seed
fixes the spike trains): the same digest is the same bytes on the wire. It runs with the
spindle resting rates the recorded digests had (DIGEST_BASES_HZ).
"""

import gc
import hashlib
import json
import sys
import time
from binascii import hexlify

import app
import config


class FakeI2C:
    """Bend Labs packets with a slowly varying stretch, and a mux that takes any write."""

    def __init__(self):
        self.n = 0

    def writeto(self, addr, buf, stop=True):
        return len(buf)

    def readfrom_into(self, addr, buf, stop=True):
        self.n += 1
        phase = (self.n >> 4) & 1023
        value = phase if phase < 512 else 1023 - phase  # a triangle: length and velocity vary
        buf[0] = 0 if self.n & 1 else 3  # angle and stretch packets alternate
        buf[1] = value & 0xFF
        buf[2] = value >> 8


class NullLink:
    def __init__(self):
        self.bytes = 0

    def write(self, buf, n):
        self.bytes += n
        return n


class HashLink:
    def __init__(self):
        self.sha = hashlib.sha256()
        self.bytes = 0

    def write(self, buf, n):
        self.sha.update(memoryview(buf)[:n])
        self.bytes += n
        return n


def build(rate_mhz, link):
    device = app.Device(config)
    device.windows.spike_log = None
    fake = FakeI2C()
    device.use_bus(fake)
    if rate_mhz != device.schedule.rate_mhz:
        device._set_rate(rate_mhz)
    device.sender.write = link.write
    return device, fake


def fake_bus_step(fake, sel, buf):
    """The bus calls of one step of the five-sensor hand, written out (a mux select and an
    angle and a stretch packet per sensor): what the fake bus adds to a step, to subtract.
    Written out, not looped, so that no loop overhead of its own is subtracted with it;
    called once per step as the step is."""
    fake.writeto(0x70, sel)
    fake.readfrom_into(0x12, buf)
    fake.readfrom_into(0x12, buf)
    fake.writeto(0x70, sel)
    fake.readfrom_into(0x12, buf)
    fake.readfrom_into(0x12, buf)
    fake.writeto(0x70, sel)
    fake.readfrom_into(0x12, buf)
    fake.readfrom_into(0x12, buf)
    fake.writeto(0x70, sel)
    fake.readfrom_into(0x12, buf)
    fake.readfrom_into(0x12, buf)
    fake.writeto(0x70, sel)
    fake.readfrom_into(0x12, buf)
    fake.readfrom_into(0x12, buf)


FAKE_BUS_READS = 10  # the readfrom_into calls of fake_bus_step
REPEATS = 5  # timings are the fastest of this many runs: the least disturbed by other load


def _time_steps(device, n):
    start = time.ticks_us()
    for _ in range(n):
        device.step(1)
    return time.ticks_diff(time.ticks_us(), start)


def _time_fake_bus(fake, n):
    buf = bytearray(3)
    sel = bytearray(1)
    start = time.ticks_us()
    for _ in range(n):
        fake_bus_step(fake, sel, buf)
    return time.ticks_diff(time.ticks_us(), start)


def timed(n, rate_mhz):
    sink = NullLink()
    device, fake = build(rate_mhz, sink)
    if len(device.fingers) != 5:
        raise ValueError("the benchmark's fake bus is that of the five-sensor hand")
    for _ in range(200):  # warm up: windows filled, buffers touched
        device.step(1)
    times = [0] * REPEATS
    reads_before = fake.n
    gc.collect()
    before = gc.mem_alloc()
    for r in range(REPEATS):
        times[r] = _time_steps(device, n)
    gc.collect()
    growth = gc.mem_alloc() - before  # over all REPEATS * n steps
    elapsed = min(times)
    per_step = (fake.n - reads_before) / (REPEATS * n)
    if per_step != FAKE_BUS_READS:  # the subtraction would not be the step's bus
        raise ValueError("%.2f bus reads per step, fake_bus_step makes 10" % per_step)
    gc.disable()
    probe = 1000
    allocated_before = gc.mem_alloc()
    for _ in range(probe):
        device.step(1)
    allocated = gc.mem_alloc() - allocated_before
    gc.enable()
    # The fake bus is Python code where the chip's machine.I2C is C: time it alone, the
    # same calls per step as the drivers make, to take it out of the firmware's figure.
    bus_us = min(_time_fake_bus(fake, n) for _ in range(REPEATS)) / n
    return {
        "us_per_sample": elapsed / n,
        "fake_bus_us_per_sample": bus_us,
        "samples": n,
        "repeats": REPEATS,
        "rate_mhz": device.schedule.rate_mhz,
        "heap_growth_bytes": growth,
        "allocated_bytes_per_sample": allocated / probe,
        "spikes": device.windows.spikes,
        "frames": device.sender.frames_sent,
        "bytes": sink.bytes,
        "i2c_reads_per_sample": per_step,
        "bus_us": device.bus_us,
        "max_rate_mhz": device.max_rate_mhz,
        "step_share_percent": app.STEP_SHARE_PERCENT,
    }


# The spindles' resting rates the wire digests (tests/test_firmware.py) were recorded with,
# before config.SPINDLE's became 0: they check the firmware's code, not its defaults.
DIGEST_BASES_HZ = {"ia_base_hz": 50.0, "ii_base_hz": 80.0}


def digest(n, rate_mhz):
    config.SPINDLE = dict(config.SPINDLE, **DIGEST_BASES_HZ)
    link = HashLink()
    device, _ = build(rate_mhz, link)
    for _ in range(n):
        device.step(1)
    return {
        "sha256": hexlify(link.sha.digest()).decode(),
        "bytes": link.bytes,
        "spikes": device.windows.spikes,
        "frames": device.sender.frames_sent,
    }


def steps(n, rate_mhz):
    """n steps and nothing else (for counting instructions: compare two n)."""
    device, fake = build(rate_mhz, NullLink())
    for _ in range(n):
        device.step(1)
    return {"i2c_reads": fake.n, "spikes": device.windows.spikes}


def bus(n, rate_mhz):
    """The fake bus's own calls of n steps, without the firmware (to subtract)."""
    _, fake = build(rate_mhz, NullLink())
    buf = bytearray(3)
    sel = bytearray(1)
    for _ in range(n):
        fake_bus_step(fake, sel, buf)
    return {"i2c_reads": fake.n}


MODES = {"time": timed, "digest": digest, "steps": steps, "bus": bus}

if __name__ == "__main__":
    print(json.dumps(MODES[sys.argv[1]](int(sys.argv[2]), int(sys.argv[3]))))
