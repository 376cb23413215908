"""Bend Labs one-axis soft angular displacement sensor (angle and linear stretch).

Not register based: the host writes 3-byte commands [code, a, b] and reads 3-byte packets
[type, lo, hi] holding a little-endian int16 (angle or stretch, both in units of 1/64: degrees
and millimetres). In polled mode every read takes a fresh sample; with stretch enabled the
packets alternate angle, stretch. Command set as in Bend Labs' one-axis HAL and SparkFun's
driver.
"""

import time
from array import array

import micropython
from micropython import const

from drivers import bus_bits
from shared_protocol.compat import ptr8, ptr16

CMD_RUN = 0
CMD_SPS = 1
CMD_RESET = 2
CMD_SET_ADDRESS = 4
CMD_POLL = 5
CMD_GET_FW_VER = 6
CMD_CALIBRATE = 7
CMD_READ_STRETCH = 8
CMD_SHUTDOWN = 9
CMD_GET_DEV_ID = 10

PACKET_SAMPLE = const(0)
PACKET_FW_VER = const(1)
PACKET_DEV_ID = const(2)
PACKET_STRETCH = const(3)

ONE_AXIS = 1
COUNTS_PER_UNIT = 64  # degrees or mm
RESET_MS = 50  # the sensor NACKs its address this long after a reset
RESET_MARGIN_MS = 10  # sleeps come up short by a tick on some ports; the chip's RC clock drifts
MAX_RATE_HZ = 500


class BendLabsOneAxis:
    def __init__(self, i2c, address=0x12):
        self.i2c = i2c
        self.address = address
        self._cmd = bytearray(3)
        self._rx = bytearray(3)
        # angle (degrees * 64) and stretch (mm * 64) of the last read (an array("h"), or a
        # view of one: a sensors.FingerBank keeps every sensor's in one array)
        self.raw = array("h", [0, 0])

    @property
    def angle_raw(self):
        return self.raw[0]

    @property
    def stretch_raw(self):
        return self.raw[1]

    def command(self, code, a=0, b=0):
        cmd = self._cmd
        cmd[0] = code
        cmd[1] = a
        cmd[2] = b
        self.i2c.writeto(self.address, cmd)

    def _reply(self, code, packet, tries=20):
        # The sensor may still hand out sample packets before it answers a query.
        for _ in range(tries):
            self.command(code)
            time.sleep_ms(2)
            self.i2c.readfrom_into(self.address, self._rx)
            if self._rx[0] == packet:
                return self._rx
        raise OSError("no reply to command %d" % code)

    def device_id(self):
        return self._reply(CMD_GET_DEV_ID, PACKET_DEV_ID)[1]

    def firmware_version(self):
        rx = self._reply(CMD_GET_FW_VER, PACKET_FW_VER)
        return rx[1] | (rx[2] << 8)

    def reset(self):
        self.command(CMD_RESET)
        time.sleep_ms(RESET_MS + RESET_MARGIN_MS)

    def set_rate(self, hz):
        period = 16384 // min(max(int(hz), 1), MAX_RATE_HZ)
        self.command(CMD_SPS, period & 0xFF, period >> 8)

    def enable_stretch(self, on=True):
        self.command(CMD_READ_STRETCH, 1 if on else 0)

    def set_polled(self, on=True):
        self.command(CMD_POLL, 1 if on else 0)

    def run(self, on=True):
        self.command(CMD_RUN, 1 if on else 0)

    def calibrate(self, step, degrees=0):
        """The sensor's own angle calibration steps (Bend Labs HAL: 0 first point at 0 deg,
        1 second point, 2 perpendicular, 3 clear), stored in its flash."""
        self.command(CMD_CALIBRATE, step, degrees)

    def setup(self, rate_hz):
        """Configure an answering sensor: polled angle + stretch. Quick: used on retries."""
        self.set_rate(rate_hz)
        self.enable_stretch(True)
        self.set_polled(True)

    def begin(self, rate_hz):
        """Reset, check that this is a one-axis sensor, and configure it (blocks ~55 ms)."""
        self.reset()
        if self.device_id() != ONE_AXIS:
            raise ValueError("not a Bend Labs one-axis sensor at 0x%02x" % self.address)
        self.setup(rate_hz)

    def wait_us(self):
        """Polled mode: a read returns at once, with no wait beyond the bus."""
        return 0

    def read_bits(self):
        """Bus clocks of one read(): two 3-byte packets."""
        return 2 * bus_bits(3)

    def read(self):
        """Take one sample: an angle packet and a stretch packet. Returns True when both
        arrived; OSError from the bus when the sensor does not answer."""
        return bool(read_sample(self.i2c, self.address, self._rx, self.raw, 0))


@micropython.viper
def read_sample(i2c, address: int, rx_buf, raw_buf, at: int) -> int:
    """A polled sample of the sensor at address: read packets into rx_buf (3 bytes) until
    an angle and a stretch packet arrived (three reads at most), their values in
    raw_buf[at] and raw_buf[at + 1] (an array("h")). Returns 1 when both came, else 0; the
    bus's OSError when the sensor does not answer. sensors.FingerBank.sample reads the
    hand's sensors the same way, inline (a call per sensor costs a tenth of its step)."""
    rx = ptr8(rx_buf)
    raw = ptr16(raw_buf)
    got = 0
    for _ in range(3):
        i2c.readfrom_into(address, rx_buf)
        kind = int(rx[0])
        value = int(rx[1]) | (int(rx[2]) << 8)  # int16, little-endian
        if value >= 32768:
            value -= 65536
        if kind == PACKET_SAMPLE:
            raw[at] = value
            got |= 1
        elif kind == PACKET_STRETCH:
            raw[at + 1] = value
            got |= 2
        if got == 3:
            return 1
    return 0
