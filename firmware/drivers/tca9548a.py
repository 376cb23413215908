"""TI TCA9548A 1-to-8 I2C multiplexer: one control register, one bit per channel."""

import micropython

from drivers import bus_bits


class TCA9548A:
    def __init__(self, i2c, address=0x70):
        self.i2c = i2c
        self.address = address
        self._buf = bytearray(1)

    def select_bits(self):
        """Bus clocks of one select()."""
        return bus_bits(1)

    @micropython.native
    def select(self, channel):
        """Connect only `channel` (0..7) to the upstream bus. Written every time rather than
        cached: after a glitch the chip may have reset to all-off without telling us."""
        self._buf[0] = self.control(channel)
        self.i2c.writeto(self.address, self._buf)

    @staticmethod
    def control(channel):
        """The control register's value that connects only `channel`: what select() writes,
        for a loop that writes it to the chip's address itself."""
        return 1 << channel

    def disable_all(self):
        self._buf[0] = 0
        self.i2c.writeto(self.address, self._buf)

    def enabled(self):
        """The mask of enabled channels, read back from the chip."""
        self.i2c.readfrom_into(self.address, self._buf)
        return self._buf[0]
