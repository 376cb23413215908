"""Drift-free sampling schedule on the device's microsecond clock.

Slot k is due at start + k * 1e9 / rate_mhz microseconds, kept exact with an integer
remainder, so no error accumulates however long the hand runs. The same slots are the
session clock: the session time of the current slot is tick * tick_us + sub_us, advanced
by exactly one period per slot, so spike times and sample times share one time base.
"""

import time

import micropython


class Schedule:
    def __init__(self, rate_mhz, tick_us):
        self.tick_us = tick_us
        self.tick = 0
        self.sub_us = 0
        self.slots = 0
        self.set_rate(rate_mhz)
        self.due_us = time.ticks_us()

    def set_rate(self, rate_mhz):
        self.rate_mhz = rate_mhz
        self._period = 1_000_000_000 // rate_mhz
        self._remainder = 1_000_000_000 % rate_mhz
        self._carry = 0
        self.period_us = self._period  # the current slot's length: the base period, one
        # more in the slots where the remainder has built up (see advance)

    @micropython.native
    def advance(self):
        """Move to the next slot (period_us becomes its length); returns the length of the
        slot just left."""
        period = self.period_us
        carry = self._carry + self._remainder
        rate = self.rate_mhz
        if carry >= rate:
            carry -= rate
        self._carry = carry
        self.period_us = self._period + (1 if carry + self._remainder >= rate else 0)
        self.due_us = time.ticks_add(self.due_us, period)
        sub = self.sub_us + period
        tick_us = self.tick_us
        self.tick += sub // tick_us
        self.sub_us = sub % tick_us
        self.slots += 1
        return period

    @micropython.native
    def late_us(self, now_us):
        """How far past the current slot's due time now is (negative: early)."""
        return time.ticks_diff(now_us, self.due_us)

    def session_us(self, now_us):
        """Session time in microseconds at now_us (for PING replies; grows past 2**30)."""
        return self.tick * self.tick_us + self.sub_us + time.ticks_diff(now_us, self.due_us)
