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
fixes the spike trains): the same digest is the same bytes on the wire.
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


def timed(n, rate_mhz):
    sink = NullLink()
    device, fake = build(rate_mhz, sink)
    for _ in range(200):  # warm up: windows filled, buffers touched
        device.step()
    gc.collect()
    before = gc.mem_alloc()
    start = time.ticks_us()
    for _ in range(n):
        device.step()
    elapsed = time.ticks_diff(time.ticks_us(), start)
    gc.collect()
    growth = gc.mem_alloc() - before
    gc.disable()
    probe = 1000
    allocated_before = gc.mem_alloc()
    for _ in range(probe):
        device.step()
    allocated = gc.mem_alloc() - allocated_before
    gc.enable()
    # The fake bus is Python code where the chip's machine.I2C is C: time it alone, the
    # same calls per step as the drivers make, to take it out of the firmware's figure.
    per_step = fake.n / (n + probe + 200)
    buf = bytearray(3)
    sel = bytearray(1)
    start = time.ticks_us()
    for _ in range(n):
        for _ in range(5):
            fake.writeto(0x70, sel)
        for _ in range(int(per_step + 0.5)):
            fake.readfrom_into(0x12, buf)
    bus_us = time.ticks_diff(time.ticks_us(), start) / n
    return {
        "us_per_sample": elapsed / n,
        "fake_bus_us_per_sample": bus_us,
        "samples": n,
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


def digest(n, rate_mhz):
    link = HashLink()
    device, _ = build(rate_mhz, link)
    for _ in range(n):
        device.step()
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
        device.step()
    return {"i2c_reads": fake.n, "spikes": device.windows.spikes}


def bus(n, rate_mhz):
    """The fake bus's own calls of n steps, without the firmware (to subtract)."""
    device, fake = build(rate_mhz, NullLink())
    per_step = len(device.fingers)
    buf = bytearray(3)
    sel = bytearray(1)
    for _ in range(n):
        for _ in range(per_step):
            fake.writeto(0x70, sel)
            fake.readfrom_into(0x12, buf)
            fake.readfrom_into(0x12, buf)
    return {"i2c_reads": fake.n}


MODES = {"time": timed, "digest": digest, "steps": steps, "bus": bus}

if __name__ == "__main__":
    print(json.dumps(MODES[sys.argv[1]](int(sys.argv[2]), int(sys.argv[3]))))
