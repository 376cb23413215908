"""The finger stretch sensors with fault isolation.

A sensor that stops answering (OSError from the bus: NACK, timeout) is marked faulted and
left alone while the others keep streaming; it is retried after a back-off that doubles up
to a limit, and comes back as soon as a retry reads it.
"""

import time
from array import array

import micropython
from micropython import const

from drivers.ads1115 import ADS1115
from drivers.bendlabs import COUNTS_PER_UNIT, PACKET_SAMPLE, PACKET_STRETCH, BendLabsOneAxis
from shared_protocol.compat import ptr8, ptr16, ptr32
from shared_protocol.constants import (
    NO_CHANNEL,
    QTY_ANGLE_DEG,
    QTY_STRETCH_MM,
    QTY_VOLT,
    RAW_MISSING,
    SENSOR_ADS1115,
    SENSOR_BENDLABS_1AXIS,
    SENSOR_FAULTED,
    SENSOR_OK,
)


class CordInput:
    """A resistive stretch cord on one ADS1115 input, with the Bend Labs driver's interface:
    begin/setup/read fill stretch_raw (ADC counts); read_bits and wait_us give a read's bus
    clocks and the time it waits beyond them.

    An ADC of its own (shared=False): each read collects the conversion the previous read
    started and starts the next, so no read waits for the ADC. An ADC shared by several
    cords converts one input at a time, so each read converts its own input and waits
    (1.2 ms at 860 SPS, per cord)."""

    def __init__(self, adc, channel, shared=False):
        self.adc = adc
        self.channel = channel
        self.shared = shared
        self.stretch_raw = 0

    def begin(self, rate_hz):
        self.setup(rate_hz)

    def setup(self, rate_hz):
        if not self.shared:
            self.adc.start(self.channel)

    def read_bits(self):
        return self.adc.sample_bits()

    def wait_us(self):
        """Time a read waits for the ADC, beyond the bus: the conversion, when shared."""
        return self.adc.conversion_us if self.shared else 0

    def read(self):
        adc = self.adc
        if self.shared:
            ok = adc.convert(self.channel)
        else:
            ok = adc.collect()
            adc.start(self.channel)
        if ok:
            self.stretch_raw = adc.raw
        return ok


class Finger:
    def __init__(self, index, name, kind, channel, driver, rest, full, retry_ms):
        self.index = index
        self.name = name
        self.kind = kind
        self.channel = channel
        self.driver = driver
        self.rest = rest
        self.span = (full - rest) or 1
        self.retry_first, self.retry_max = retry_ms
        self.state = SENSOR_OK
        self.faults = 0
        self.backoff_ms = self.retry_first
        self.retry_at_ms = 0
        self.l_q12 = 0  # normalised length of sample()'s last good reading, Q12 (the
        # FingerBank's loop writes its lengths array instead)

    def bus_us(self, mux, i2c_hz):
        """Time one sample of this sensor holds the bus (and waits), in microseconds."""
        bits = self.driver.read_bits()
        if self.channel != NO_CHANNEL:
            bits += mux.select_bits()
        return bits * 1_000_000 // i2c_hz + self.driver.wait_us()

    def raw_columns(self):
        """(quantity, scale) of this sensor's RAW columns."""
        if self.kind == SENSOR_BENDLABS_1AXIS:
            unit = 1 / COUNTS_PER_UNIT
            return ((QTY_ANGLE_DEG, unit), (QTY_STRETCH_MM, unit))
        return ((QTY_VOLT, self.driver.adc.volts_per_count()),)

    def raw_values(self, out, at):
        """Write this sensor's RAW values into out[at:]; return the next index."""
        ok = self.state == SENSOR_OK
        if self.kind == SENSOR_BENDLABS_1AXIS:
            out[at] = self.driver.angle_raw if ok else RAW_MISSING
            at += 1
        out[at] = self.driver.stretch_raw if ok else RAW_MISSING
        return at + 1

    def _select(self, mux):
        if self.channel != NO_CHANNEL:
            mux.select(self.channel)

    def begin(self, mux, rate_hz, now_ms):
        try:
            self._select(mux)
            self.driver.begin(rate_hz)
        except (OSError, ValueError):
            self.fault(now_ms)

    @micropython.native
    def sample(self, mux, rate_hz, now_ms):
        """Read the sensor; True with l_q12 updated if it answered."""
        if self.state != SENSOR_OK:
            if time.ticks_diff(now_ms, self.retry_at_ms) < 0:
                return False
            try:
                self._select(mux)
                self.driver.setup(rate_hz)
            except OSError:
                self.fault(now_ms)
                return False
        driver = self.driver
        try:
            if self.channel != NO_CHANNEL:
                mux.select(self.channel)
            if not driver.read():
                return False
        except OSError:
            self.fault(now_ms)
            return False
        if self.state != SENSOR_OK:
            self.state = SENSOR_OK
            self.backoff_ms = self.retry_first
        self.l_q12 = ((driver.stretch_raw - self.rest) << 12) // self.span
        return True

    def fault(self, now_ms):
        """The sensor did not answer: mark it faulted, and retry after the back-off."""
        if self.state == SENSOR_OK:
            self.faults += 1
            self.state = SENSOR_FAULTED
            self.backoff_ms = self.retry_first
        else:
            self.backoff_ms = min(2 * self.backoff_ms, self.retry_max)
        self.retry_at_ms = time.ticks_add(now_ms, self.backoff_ms)


_NO_CHANNEL = const(255)  # NO_CHANNEL, as viper sees it
_FAST = const(0)  # FingerBank.table's columns
_CHANNEL = const(1)
_CONTROL = const(2)
_ADDRESS = const(3)
_COLUMNS = const(4)
_SIGNED = const(0x20000000)  # offset of signed values behind viper's unsigned loads


class FingerBank:
    """Every finger's sensor read in one pass: the sample slot's hot path.

    A Bend Labs sensor that is up is read here, in viper, as its driver's read_sample
    reads it: the mux select, the packets, the normalised length, and no call per sensor
    (each call or attribute lookup costs the interpreter as much as a few dozen
    arithmetic operations). Any other sensor, and a faulted one (its retries and
    back-off), goes through its Finger's sample(). The mux and the sensors share the bus
    the Fingers were built on (use_bus changes it for all).
    """

    def __init__(self, fingers, mux):
        n = len(fingers)
        self.fingers = fingers
        self.mux = mux
        self.n = n
        self.rx = bytearray(3)
        self.select = bytearray(1)  # the mux's control byte, written before each read
        # Per finger: 1 when read in the loop (a Bend Labs sensor that is up), its mux
        # channel, the mux control byte that selects it, its I2C address.
        self.table = bytearray(_COLUMNS * n)
        # The Bend Labs drivers' angle and stretch live here (their raw is a view of it).
        self.raw = array("h", [0] * (2 * n))
        # rest and span of each sensor's calibration (+ _SIGNED), for the normalised length
        self.calibration = array("i", [0] * (2 * n))
        view = memoryview(self.raw)
        for i, f in enumerate(fingers):
            at = _COLUMNS * i
            self.table[at + _CHANNEL] = f.channel
            self.table[at + _CONTROL] = mux.control(f.channel & 7)
            if f.kind == SENSOR_BENDLABS_1AXIS:
                self.table[at + _ADDRESS] = f.driver.address
                f.driver.raw = view[2 * i : 2 * i + 2]
            self.calibration[2 * i] = f.rest + _SIGNED
            self.calibration[2 * i + 1] = f.span + _SIGNED
        self.use_bus(mux.i2c)

    def use_bus(self, i2c):
        """Put the mux, every sensor and this loop on another bus (a test's, a benchmark's)."""
        self.i2c = self.mux.i2c = i2c
        for f in self.fingers:
            if f.kind == SENSOR_BENDLABS_1AXIS:
                f.driver.i2c = i2c
            else:
                f.driver.adc.i2c = i2c
        self.refresh()

    def refresh(self):
        """Take the Fingers' states (after their begin(), which may fault them): the loop
        reads a Bend Labs sensor itself only while it is up."""
        for i, f in enumerate(self.fingers):
            up = f.kind == SENSOR_BENDLABS_1AXIS and f.state == SENSOR_OK
            self.table[_COLUMNS * i + _FAST] = up

    @micropython.viper
    def sample(self, lengths_buf, present_buf, rate_hz: int) -> int:
        """Read every sensor: lengths[i] (an array("i"), Q12) and present[i] = 1 where
        sensor i answered, present[i] = 0 where not. Returns how many answered."""
        fingers = self.fingers
        table = ptr8(self.table)
        calibration = ptr32(self.calibration)
        lengths = ptr32(lengths_buf)
        present = ptr8(present_buf)
        raw_buf = self.raw
        raw = ptr16(raw_buf)
        select_buf = self.select
        select = ptr8(select_buf)
        i2c = self.i2c
        mux_address = self.mux.address
        rx = self.rx
        rx_bytes = ptr8(rx)
        angle_packet = int(PACKET_SAMPLE)  # imported names are objects in viper code
        stretch_packet = int(PACKET_STRETCH)
        answered = 0
        for i in range(int(self.n)):
            got = 0
            at = _COLUMNS * i
            if table[at + _FAST]:
                try:
                    if table[at + _CHANNEL] != _NO_CHANNEL:
                        select[0] = table[at + _CONTROL]
                        i2c.writeto(mux_address, select_buf)
                    # bendlabs.read_sample, inline: a call per sensor would cost a tenth
                    # of the whole step. Packets until an angle and a stretch came.
                    address = table[at + _ADDRESS]
                    for _ in range(3):
                        i2c.readfrom_into(address, rx)
                        kind = int(rx_bytes[0])
                        value = int(rx_bytes[1]) | (int(rx_bytes[2]) << 8)  # int16, LE
                        if value >= 32768:
                            value -= 65536
                        if kind == angle_packet:
                            raw[2 * i] = value
                            got |= 1
                        elif kind == stretch_packet:
                            raw[2 * i + 1] = value
                            got |= 2
                        if got == 3:
                            break
                    got = 1 if got == 3 else 0
                except OSError:
                    got = 0  # a packet may have come before the bus failed
                    table[at + _FAST] = 0
                    fingers[i].fault(time.ticks_ms())
                if got:
                    stretch = int(raw[2 * i + 1])
                    if stretch >= 32768:  # viper loads do not sign-extend
                        stretch -= 65536
                    rest = int(calibration[2 * i]) - _SIGNED
                    span = int(calibration[2 * i + 1]) - _SIGNED
                    lengths[i] = ((stretch - rest) << 12) // span  # as Finger.sample
            else:
                f = fingers[i]
                if f.sample(self.mux, rate_hz, time.ticks_ms()):
                    got = 1
                    lengths[i] = int(f.l_q12)
                    table[at + _FAST] = 1 if f.kind == SENSOR_BENDLABS_1AXIS else 0
            present[i] = got
            answered += got
        return answered


_KINDS = {"bendlabs": SENSOR_BENDLABS_1AXIS, "ads1115": SENSOR_ADS1115}


def build_fingers(config, i2c, calibration):
    """The Finger objects of config.SENSORS, with calibration {name: (rest, full)}."""
    fingers = []
    adcs = {}
    cords_per_adc = {}
    for _, kind, channel, address, _ in config.SENSORS:
        if kind == "ads1115":
            cords_per_adc[(channel, address)] = cords_per_adc.get((channel, address), 0) + 1
    for index, (name, kind, channel, address, adc_input) in enumerate(config.SENSORS):
        if kind not in _KINDS:
            raise ValueError("unknown sensor kind %r in config.SENSORS" % kind)
        if kind == "bendlabs":
            driver = BendLabsOneAxis(i2c, address)
        else:
            key = (channel, address)
            if key not in adcs:
                adcs[key] = ADS1115(
                    i2c, address, config.ADS1115_FULL_SCALE_V, config.ADS1115_RATE_SPS
                )
            driver = CordInput(adcs[key], adc_input, shared=cords_per_adc[key] > 1)
        rest, full = calibration.get(name, (0, 1))
        fingers.append(
            Finger(index, name, _KINDS[kind], channel, driver, rest, full, config.FAULT_RETRY_MS)
        )
    return fingers
