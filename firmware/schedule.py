"""Drift-free sampling schedule on the device's microsecond clock.

Slot k is due at start + k * 1e9 / rate_mhz microseconds, kept exact with an integer
remainder, so no error accumulates however long the hand runs. The same slots are the
session clock: the session time of the current slot is tick * tick_us + sub_us, advanced
by exactly one period per slot, so spike times and sample times share one time base.

The current slot is `slot`, an array("i") that the hot path reads through one pointer:

    slot[0] tick       the session tick the slot starts in
    slot[1] sub_us     microseconds into that tick (0 .. tick_us - 1)
    slot[2] tick_us    microseconds per tick
    slot[3] period_us  the slot's length: the base period, one more in the slots where the
                       remainder has built up
    slot[4] end_tick   the tick the slot ends in: tick + (sub_us + period_us) // tick_us

Ticks are 32-bit: a session runs for 2**31 ticks (24.8 days at 1 ms), as the spindle
encoder's viper code on a 32-bit port allows.
"""

import time
from array import array

import micropython
from micropython import const

from shared_protocol.compat import ptr32

_TICK = const(0)
_SUB_US = const(1)
_TICK_US = const(2)
_PERIOD_US = const(3)
_END_TICK = const(4)
# after the slot, the schedule's own counters
_BASE_US = const(5)  # 1e9 // rate_mhz
_REMAINDER = const(6)  # 1e9 % rate_mhz
_CARRY = const(7)  # remainder built up, 0 .. rate_mhz - 1
_RATE_MHZ = const(8)
_SLOTS = const(9)  # slots left since the start
_FIELDS = const(10)


class Schedule:
    def __init__(self, rate_mhz, tick_us):
        self._state = array("i", [0] * _FIELDS)
        self.slot = memoryview(self._state)[:_BASE_US]
        self._state[_TICK_US] = tick_us
        self.set_rate(rate_mhz)
        self.due_us = time.ticks_us()

    def set_rate(self, rate_mhz):
        state = self._state
        state[_RATE_MHZ] = rate_mhz
        state[_BASE_US] = 1_000_000_000 // rate_mhz
        state[_REMAINDER] = 1_000_000_000 % rate_mhz
        state[_CARRY] = 0
        state[_PERIOD_US] = state[_BASE_US]
        state[_END_TICK] = state[_TICK] + (state[_SUB_US] + state[_PERIOD_US]) // state[_TICK_US]

    @property
    def tick(self):
        return self._state[_TICK]

    @property
    def sub_us(self):
        return self._state[_SUB_US]

    @property
    def tick_us(self):
        return self._state[_TICK_US]

    @property
    def period_us(self):
        return self._state[_PERIOD_US]

    @property
    def rate_mhz(self):
        return self._state[_RATE_MHZ]

    @property
    def slots(self):
        return self._state[_SLOTS]

    @micropython.viper
    def advance(self) -> int:
        """Move to the next slot; returns the length of the slot just left."""
        state = ptr32(self._state)
        period = int(state[_PERIOD_US])
        rate = int(state[_RATE_MHZ])
        remainder = int(state[_REMAINDER])
        carry = int(state[_CARRY]) + remainder
        if carry >= rate:
            carry -= rate
        state[_CARRY] = carry
        next_period = int(state[_BASE_US]) + (1 if carry + remainder >= rate else 0)
        tick_us = int(state[_TICK_US])
        sub = int(state[_SUB_US]) + period
        tick = int(state[_TICK]) + sub // tick_us
        sub = sub % tick_us
        state[_TICK] = tick
        state[_SUB_US] = sub
        state[_PERIOD_US] = next_period
        state[_END_TICK] = tick + (sub + next_period) // tick_us
        state[_SLOTS] = int(state[_SLOTS]) + 1
        self.due_us = time.ticks_add(self.due_us, period)
        return period

    @micropython.native
    def late_us(self, now_us):
        """How far past the current slot's due time now is (negative: early)."""
        return time.ticks_diff(now_us, self.due_us)

    def session_us(self, now_us):
        """Session time in microseconds at now_us (for PING replies; grows past 2**30)."""
        return self.tick * self.tick_us + self.sub_us + time.ticks_diff(now_us, self.due_us)
