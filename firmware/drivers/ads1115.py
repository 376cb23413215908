"""TI ADS1115 16-bit ADC, for stretch sensors that are resistive cords in a divider.

Single-shot conversions: start() writes the config register with OS set, the result is read
once the OS bit reads back 1. At 860 SPS a conversion takes 1.2 ms. The chip ignores a start
while it is converting (the new MUX setting waits for the next one), so a conversion must
finish before another channel's starts.
"""

import time

from drivers import bus_bits

REG_CONVERSION = 0
REG_CONFIG = 1
_FULL_SCALES = (6.144, 4.096, 2.048, 1.024, 0.512, 0.256)
_RATES = (8, 16, 32, 64, 128, 250, 475, 860)


class ADS1115:
    def __init__(self, i2c, address=0x48, full_scale_v=4.096, rate_sps=860):
        self.i2c = i2c
        self.address = address
        self.full_scale_v = full_scale_v
        self._pga = _FULL_SCALES.index(full_scale_v)
        self._dr = _RATES.index(rate_sps)
        self._buf = bytearray(2)
        self.raw = 0
        # The datasheet allows the data rate to be 10 % slow; poll from there on.
        self.conversion_us = 1_100_000 // rate_sps

    def start(self, channel):
        """Start a single-shot conversion of AIN`channel` (0..3) against GND."""
        config = (
            0x8000  # OS: start
            | ((4 + channel) << 12)  # MUX: AINx vs GND
            | (self._pga << 9)
            | 0x0100  # MODE: single shot
            | (self._dr << 5)
            | 0x0003  # comparator off
        )
        self._buf[0] = config >> 8
        self._buf[1] = config & 0xFF
        self.i2c.writeto_mem(self.address, REG_CONFIG, self._buf)

    def ready(self):
        self.i2c.readfrom_mem_into(self.address, REG_CONFIG, self._buf)
        return bool(self._buf[0] & 0x80)

    def collect(self):
        """Read the last conversion into .raw (counts); False if it is not finished."""
        if not self.ready():
            return False
        self.i2c.readfrom_mem_into(self.address, REG_CONVERSION, self._buf)
        v = (self._buf[0] << 8) | self._buf[1]
        self.raw = v - 65536 if v & 0x8000 else v
        return True

    def convert(self, channel, tries=10):
        """Start a conversion of `channel`, wait for it, read it into .raw; False if the
        chip never finished (it is answering but stuck)."""
        self.start(channel)
        time.sleep_us(self.conversion_us)
        for _ in range(tries):
            if self.collect():
                return True
            time.sleep_us(self.conversion_us >> 3)
        return False

    def sample_bits(self):
        """Bus clocks of one conversion's start, ready poll and read."""
        return bus_bits(2, register=True) + 2 * bus_bits(2, register=True, read=True)

    def volts_per_count(self):
        return self.full_scale_v / 32768
