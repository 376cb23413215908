"""Firmware checks that run inside the MicroPython unix port; test_firmware.py runs them.

    micropython firmware_checks.py NAME [ARGS]

with firmware/ and the repository root on MICROPYPATH, so the firmware's own modules import
as they do on the board and its drivers talk to the simulated chips of hil_sim.devices.
Each check prints one JSON line of measurements; the assertions live in test_firmware.py.
"""

import gc
import json
import math
import random
import sys
import time
from array import array

import config
from drivers.ads1115 import ADS1115 as AdcDriver
from drivers.bendlabs import BendLabsOneAxis as BendDriver
from drivers.tca9548a import TCA9548A as MuxDriver
from hil_sim.devices.ads1115 import ADS1115 as AdcChip
from hil_sim.devices.bendlabs import BendLabsOneAxis as BendChip
from hil_sim.devices.bus import I2CBus
from hil_sim.devices.tca9548a import TCA9548A as MuxChip
from schedule import Schedule
from sensors import CordInput, Finger, FingerBank, build_fingers
from shared_protocol.constants import SENSOR_BENDLABS_1AXIS, SENSOR_FAULTED, SENSOR_OK
from spindle import SpindleEncoder, draw_exp

PERIOD_US = 6667


class SpikeRecorder:
    """The encoder's sink: keeps (neuron, tick) of every spike."""

    def __init__(self):
        self.spikes = []

    def add_spikes(self, neurons, ticks, n):
        for i in range(n):
            self.spikes.append((neurons[i], ticks[i]))


class NullSink:
    def add_spikes(self, neurons, ticks, n):
        pass


def _hand(sources, adc_volts=None):
    """A root bus with the mux at 0x70, a Bend Labs sensor on channels 0..len(sources)-1, and
    optionally an ADS1115 on channel 7 whose inputs read adc_volts."""
    bus = I2CBus()
    mux = bus.attach(MuxChip())
    chips = [mux.channel(i).attach(BendChip(source=s)) for i, s in enumerate(sources)]
    if adc_volts is not None:
        mux.channel(7).attach(AdcChip(source=lambda channel, t: adc_volts[channel]))
    return bus, chips


def drivers():
    """The firmware drivers against the chip models: routing, values, NACKs."""
    sources = [(lambda t, k=k: (10.0 * k + 0.5, 2.0 * k + 0.25)) for k in range(5)]
    bus, chips = _hand(sources, adc_volts=(0.5, 1.25, 2.0, 3.5))
    mux = MuxDriver(bus)
    out = {"angle_raw": [], "stretch_raw": [], "mask": [], "device_id": []}
    for k in range(5):
        mux.select(k)
        out["mask"].append(mux.enabled())
        sensor = BendDriver(bus)
        sensor.begin(150)
        out["device_id"].append(sensor.device_id())
        sensor.read()
        out["angle_raw"].append(sensor.angle_raw)
        sensor.read()
        out["stretch_raw"].append(sensor.stretch_raw)
    out["polled"] = [c.polled and c.stretch for c in chips]
    mux.select(5)  # nothing on channel 5
    try:
        BendDriver(bus).read()
        out["empty_channel"] = "answered"
    except OSError as error:
        out["empty_channel"] = "OSError %d" % error.args[0]
    mux.select(7)
    adc = AdcDriver(bus)
    shared = [CordInput(adc, channel, shared=True) for channel in range(4)]
    for cord in shared:
        cord.begin(150)
    out["shared_cord_volts"] = []
    for _ in range(3):  # round robin, as the sample loop reads them
        for cord in shared:
            cord.read()
        out["shared_cord_volts"].append([c.stretch_raw * adc.volts_per_count() for c in shared])
    own = CordInput(adc, 2)
    own.begin(150)
    out["own_cord_volts"] = []
    for _ in range(3):
        time.sleep_ms(7)  # one sample period: the conversion started last time is done
        out["own_cord_volts"].append(
            own.stretch_raw * adc.volts_per_count() if own.read() else None
        )
    return out


class _MixedHand:
    """A config of three Bend Labs sensors on mux channels 0-2 and two cords on one ADS1115
    behind channel 7."""

    SENSORS = (
        ("a", "bendlabs", 0, 0x12, 0),
        ("b", "bendlabs", 1, 0x12, 0),
        ("c", "bendlabs", 2, 0x12, 0),
        ("d", "ads1115", 7, 0x48, 0),
        ("e", "ads1115", 7, 0x48, 1),
    )
    ADS1115_FULL_SCALE_V = 4.096
    ADS1115_RATE_SPS = 860
    FAULT_RETRY_MS = (100, 800)
    CALIBRATION = {"a": (0, 640), "b": (64, 704), "c": (0, 1280), "d": (0, 16000), "e": (-8, 32000)}


def bank():
    """The sample loop (sensors.FingerBank) on a mixed hand: its lengths against each
    Finger's own formula, a NACKing Bend Labs sensor isolated and back after its back-off."""
    bus, chips = _hand([(lambda t, k=k: (1.0, 5.0 + k)) for k in range(3)], (1.0, 2.0, 0, 0))
    fingers = build_fingers(_MixedHand, bus, _MixedHand.CALIBRATION)
    mux = MuxDriver(bus)
    for f in fingers:
        f.begin(mux, 150, time.ticks_ms())
    bank = FingerBank(fingers, mux)
    lengths = array("i", [0] * 5)
    present = bytearray(5)
    runs = []

    def run():
        answered = bank.sample(lengths, present, 150)
        raws = [f.driver.stretch_raw for f in fingers]
        runs.append({"answered": answered, "present": list(present), "lengths": list(lengths),
                     "raws": raws, "states": [f.state for f in fingers]})  # fmt: skip

    for _ in range(3):
        run()
    chips[1].nack = True
    run()
    run()
    chips[1].nack = False
    time.sleep_ms(120)  # past the first back-off (100 ms)
    run()
    run()
    bank.use_bus(_SecondReadFails(bus))  # the thumb's angle packet comes, then the bus fails
    run()
    return {"runs": runs, "calibration": [_MixedHand.CALIBRATION[f.name] for f in fingers]}


class _SecondReadFails:
    """A bus whose second read fails (EIO), as a sensor that stops answering mid-sample."""

    def __init__(self, bus):
        self.bus = bus
        self.reads = 0

    def writeto(self, addr, buf, stop=True):
        return self.bus.writeto(addr, buf, stop)

    def writeto_mem(self, *args, **kwargs):  # the ADC's transfers pass through
        return self.bus.writeto_mem(*args, **kwargs)

    def readfrom_mem_into(self, *args, **kwargs):
        return self.bus.readfrom_mem_into(*args, **kwargs)

    def readfrom_into(self, addr, buf, stop=True):
        self.reads += 1
        if self.reads == 2:
            raise OSError(5)
        return self.bus.readfrom_into(addr, buf, stop)


def faults():
    """Finger fault isolation: a NACKing sensor is marked, backed off and recovered; the others
    keep reading."""
    bus, chips = _hand([(lambda t, k=k: (0.0, 5.0 + k)) for k in range(5)])
    mux = MuxDriver(bus)
    fingers = [
        Finger(k, "f%d" % k, SENSOR_BENDLABS_1AXIS, k, BendDriver(bus), 0, 640, (100, 800))
        for k in range(5)
    ]
    for f in fingers:
        f.begin(mux, 150, 0)
    chips[3].nack = True
    now = 0
    attempts = []  # times at which finger 3 was actually tried while faulted
    ok_counts = [0] * 5
    for _ in range(600):  # 4 s of 150 Hz samples on a simulated millisecond clock
        now += 7
        before = fingers[3].retry_at_ms
        for f in fingers:
            if f.sample(mux, 150, now):
                ok_counts[f.index] += 1
        if fingers[3].retry_at_ms != before:
            attempts.append(now)
    faulted_state = fingers[3].state
    chips[3].nack = False
    recovered_after = None
    for step in range(200):
        now += 7
        if fingers[3].sample(mux, 150, now):
            recovered_after = step
            break
    return {
        "ok_counts": ok_counts,
        "faulted": faulted_state == SENSOR_FAULTED,
        "fault_events": fingers[3].faults,
        "retry_times": attempts,
        "recovered_after_samples": recovered_after,
        "state_after": "ok" if fingers[3].state == SENSOR_OK else "faulted",
        "lengths_q12": [f.l_q12 for f in fingers],
    }


def _one(encoder, l_q12):
    """Feed one sensor's length (None: no reading)."""
    encoder.update(array("i", [l_q12 or 0]), bytearray([l_q12 is not None]))


def spindle_rates():
    """Static rates at a few lengths, and Ia's response to stretching velocity."""
    encoder = SpindleEncoder(1, config.SPINDLE, PERIOD_US)
    static = []
    for length in (0.0, 0.25, 0.5, 1.0):
        _one(encoder, None)
        for _ in range(100):
            _one(encoder, int(length * 4096))
        static.append((length, encoder.rate_q4[0] / 16, encoder.rate_q4[1] / 16))
    # A ramp at constant velocity: 0.5 of the length per second.
    _one(encoder, None)
    ramp = []
    for k in range(150):
        _one(encoder, int(4096 * 0.5 * k / 150))
        ramp.append((encoder.rate_q4[0] / 16, encoder.rate_q4[1] / 16))
    return {"static": static, "ramp_end": ramp[-1], "velocity_q8": encoder.velocity_q8(0)}


def spindle_poisson(seed, seconds):
    """Spike counts and inter-spike intervals at constant length."""
    random.seed(seed)
    encoder = SpindleEncoder(1, config.SPINDLE, PERIOD_US)
    sink = SpikeRecorder()
    n = int(seconds * 150)
    tick_us = 1000
    sub = 0
    tick = 0
    lengths = array("i", [2048])
    present = bytearray([1])
    slot = array("i", [0, 0, tick_us, PERIOD_US])
    for _ in range(n):
        encoder.update(lengths, present)
        slot[0] = tick
        slot[1] = sub
        encoder.emit(slot, sink)
        sub += PERIOD_US
        tick += sub // tick_us
        sub %= tick_us
    counts = [0, 0]
    isi = [[], []]
    last = [None, None]
    for neuron, t in sink.spikes:
        counts[neuron] += 1
        if last[neuron] is not None:
            isi[neuron].append(t - last[neuron])
        last[neuron] = t
    stats = []
    for j in range(2):
        m = sum(isi[j]) / len(isi[j])
        var = sum((x - m) ** 2 for x in isi[j]) / len(isi[j])
        stats.append({"mean_isi_ms": m, "cv": math.sqrt(var) / m})
    return {
        "duration_s": n * PERIOD_US / 1e6,
        "counts": counts,
        "rates_hz": [encoder.rate_q4[0] / 16, encoder.rate_q4[1] / 16],
        "isi": stats,
        "first": sink.spikes[:20],
    }


def exp_moments(n):
    random.seed(5)
    total = total_sq = 0.0
    for _ in range(n):
        x = draw_exp() / 4096
        total += x
        total_sq += x * x
    mean = total / n
    return {"mean": mean, "var": total_sq / n - mean * mean}


def schedule(rate_mhz, slots):
    """Sum of slot lengths and the session clock after `slots` slots."""
    s = Schedule(rate_mhz, 1000)
    start = s.due_us
    total = 0
    for _ in range(slots):
        total += s.advance()
    return {
        "total_us": total,
        "session_us": s.tick * 1000 + s.sub_us,
        "due_moved_us": time.ticks_diff(s.due_us, start) if slots < 100_000 else None,
        "exact_us": slots * 1_000_000_000 // rate_mhz,
    }


def alloc(samples):
    """Heap bytes allocated by the encoder's hot path (update + emit) in steady state."""
    random.seed(1)
    encoder = SpindleEncoder(5, config.SPINDLE, PERIOD_US)
    sink = NullSink()
    trace = [array("i", [int(2048 + 1800 * math.sin(k / 40))] * 5) for k in range(256)]
    present = bytearray([1] * 5)
    slot = array("i", [0, 0, 1000, PERIOD_US])
    for k in range(50):  # warm up: first samples set `live`
        encoder.update(trace[k & 255], present)
        slot[0] = k
        encoder.emit(slot, sink)
    gc.collect()
    gc.disable()
    before = gc.mem_alloc()
    for k in range(samples):
        encoder.update(trace[k & 255], present)
        slot[0] = k * 7
        encoder.emit(slot, sink)
    allocated = gc.mem_alloc() - before
    gc.enable()
    return {"heap_bytes": allocated, "samples": samples}


def trace(path, n_fingers, rate_hz, *times):
    """The HIL world's stretch trace read back at these times, for every finger, and the
    heap it left free (a long run's trace is larger than the heap)."""
    from hil_sim.target.world import Trace

    t = Trace(path, int(n_fingers), float(rate_hz))
    values = [list(t.at(f, float(x))) for x in times for f in range(t.n_fingers)]
    gc.collect()
    return {"values": values, "samples": t.n_samples, "heap_free": gc.mem_free()}


CHECKS = {
    "bank": bank,
    "trace": trace,
    "drivers": drivers,
    "faults": faults,
    "spindle_rates": spindle_rates,
    "spindle_poisson": lambda seed, seconds: spindle_poisson(int(seed), float(seconds)),
    "exp_moments": lambda n: exp_moments(int(n)),
    "schedule": lambda rate, slots: schedule(int(rate), int(slots)),
    "alloc": lambda samples: alloc(int(samples)),
}

if __name__ == "__main__":
    print(json.dumps(CHECKS[sys.argv[1]](*sys.argv[2:])))
