"""Muscle-spindle encoder: finger stretch -> Ia and II afferent spike trains, on the device.

Rate model: Prochazka and Gorassini (1998), in the form used by the neuromechanical models of
Moraud et al. (2016) and Formento et al. (2018):

    Ia = ia_base + ia_length * s + ia_velocity_gain * sign(v) |v|^0.6 + 50 f
    II = ii_base + ii_length * s + 20 f                          (impulses/s, clamped to 0..max)

with s the muscle stretch in mm, v = ds/dt in mm/s, f the fusimotor (gamma) drive in 0..1.
Here s = L * excursion_mm, L the calibrated normalised length of the finger's stretch sensor
(0 at rest, 1 at full flexion), and v is the first-order low-pass (time constant
velocity_tau_ms) of the sample-to-sample difference of s. Why this model rather than
Mileusnic et al. (2006), which Vannucci et al. (2017) use: it is algebraic, so it holds at a
150 Hz sample rate without integrating the stiff intrafusal tension ODEs; it keeps the
properties the classifier needs (II codes length, Ia length and, through the power law,
velocity, with the 0.5-0.6 exponent of Prochazka and Gorassini); and it runs in integer
arithmetic on the ESP32.

Spikes: an inhomogeneous Poisson process whose rate is constant over each sample interval,
drawn by time rescaling: each neuron keeps the intensity still needed for its next spike,
an Exp(1) draw; an interval consumes rate x duration of it and emits a spike wherever the
need runs out. The cost grows with samples and spikes, not with the tick.

Fixed point, so that nothing allocates (floats are heap objects on the ESP32): lengths in
Q12, stretch, velocity and rates in Q8 (x256), intensities in 1/4096 of a spike. The hot
path is viper code (machine-word integers), and every intermediate stays below 2**30, the
small-int range of MicroPython on 32-bit ports, for every sample rate the firmware accepts
and every parameter inside ENCODER_PARAM_RANGES (tests/test_firmware_ranges.py checks each
operation at the extremes). The products that would not fit are split exactly:
a * b >> n == (a >> n) * b + ((a & (2**n - 1)) * b >> n) for integers of either sign. Under
CPython (the host's encoder runs this module) the same code gives the same integers.
"""

import math
from array import array
from random import getrandbits

import micropython
from micropython import const

from shared_protocol.compat import ptr8, ptr16, ptr32  # viper's casts; CPython's stand-ins
from shared_protocol.constants import ENCODER_PARAM_NAMES, ENCODER_PARAM_RANGES

_EXP_BITS = const(10)  # Exp(1) by inverse CDF: 1024-entry table, interpolated with 10 more bits
_EXP_MASK = const(1023)
_UNITS = const(4096)  # intensity units per spike
# rate (Hz x 16) x period (us) / _US_HZ16_PER_UNIT = intensity units: 16e6 / 4096 = 3906.25,
# rounded down since version 0.1.0 (the rates come out 0.006 % high), kept for the same spikes.
_US_HZ16_PER_UNIT = const(3906)
_SMALL_INT = const(0x3FFFFFFF)  # 2**30 - 1
_DS_MAX = const(16384)  # largest stretch step per sample, Q8 (64 mm): a glitch, not a finger
_L_MAX = const(8192)  # normalised length clamp, Q12 (twice full flexion)
_SPIKE_BATCH = const(64)  # spikes handed to the sink at once (a 150 Hz sample has <= 34)

# The fixed-point coefficients, one array('i') that the viper code reads through a pointer
# (one attribute lookup per call instead of one per coefficient). All are non-negative
# except the signed ones, which are stored with this offset (viper loads do not sign-extend).
_SIGNED = const(0x20000000)
_IA0 = const(0)  # Ia base rate, Q8 Hz (+ _SIGNED)
_IA_LEN = const(1)  # Ia length gain, Q8 Hz/mm (+ _SIGNED)
_IA_VEL = const(2)  # Ia velocity gain, Q8
_II0 = const(3)  # II base rate, Q8 Hz (+ _SIGNED)
_II_LEN = const(4)  # II length gain, Q8 Hz/mm (+ _SIGNED)
_FUS_IA = const(5)  # fusimotor drive's Ia rate, Q8 Hz
_FUS_II = const(6)  # fusimotor drive's II rate, Q8 Hz
_EXC = const(7)  # excursion, Q8 mm
_MAX = const(8)  # rate ceiling, Q8 Hz
_ALPHA = const(9)  # velocity filter weight, Q12
_PER_S_HI = const(10)  # samples per second, Q8: the integer part
_PER_S_LO = const(11)  # and the fraction (low 8 bits)
_N_COEFFICIENTS = const(12)
# The rest of the state follows the coefficients in the same array, so that the hot path
# reaches all of it through one pointer: the number of sensors, then per sensor its stretch
# and velocity (Q8, + _SIGNED), whether it has a previous sample, then per afferent its rate
# (Hz x 16) and the intensity its next spike still needs (1/4096 of a spike).
_N_SENSORS = const(12)
_PER_SENSOR = const(13)  # where the per-sensor sections start


def _exp_table():
    n = 1 << _EXP_BITS
    t = array("H", [0] * (n + 1))
    for i in range(n):
        t[i] = int(-math.log(1 - i / n) * _UNITS + 0.5)
    t[n] = int(-math.log(0.5 / n) * _UNITS + 0.5)  # the last bin's tail, cut at 1/2048
    return t


def _pow06_table():
    # (i / 8) ** 0.6 in Q10 for velocities 0 .. 128 mm/s in steps of 1/8 mm/s; larger ones
    # are scaled down by 32 (32 ** 0.6 = 8 exactly) until they fit.
    return array("H", [int((i / 8) ** 0.6 * 1024 + 0.5) for i in range(1024)])


_EXP = _exp_table()
_POW06 = _pow06_table()


@micropython.viper
def draw_exp() -> int:
    """An Exp(1) variate in 1/4096 units (at least 1)."""
    table = ptr16(_EXP)
    u = int(getrandbits(2 * _EXP_BITS))
    i = u >> _EXP_BITS
    a = int(table[i])
    e = a + (((int(table[i + 1]) - a) * (u & _EXP_MASK)) >> _EXP_BITS)
    return e if e > 0 else 1


@micropython.viper
def _mul_div(a: int, b: int, c: int) -> int:
    """a * b // c, exact, for 0 <= a <= c < 2**22 and 0 <= b < 2**21, with every
    intermediate below 2**30: long division of a * b by c in three 7-bit digits of b."""
    t = a * (b >> 14)
    q = t // c
    t = ((t - q * c) << 7) + a * ((b >> 7) & 127)
    q = (q << 7) + t // c
    t = ((t % c) << 7) + a * (b & 127)
    return (q << 7) + t // c


class SpindleEncoder:
    """Ia (neuron 2 i) and II (neuron 2 i + 1) afferents of n_sensors stretch sensors."""

    def __init__(self, n_sensors, params, period_us):
        self.n_sensors = n_sensors
        n = 2 * n_sensors
        state = array("i", [0] * (_PER_SENSOR + 3 * n_sensors + 2 * n))
        state[_N_SENSORS] = n_sensors
        for i in range(2 * n_sensors):  # stretch and velocity 0
            state[_PER_SENSOR + i] = _SIGNED
        self._state = state
        view = memoryview(state)
        self.k = view[:_N_COEFFICIENTS]
        self._s = view[_PER_SENSOR : _PER_SENSOR + n_sensors]
        self._v = view[_PER_SENSOR + n_sensors : _PER_SENSOR + n]
        self.rate_q4 = view[_PER_SENSOR + 3 * n_sensors : _PER_SENSOR + 3 * n_sensors + n]
        self.need = view[_PER_SENSOR + 3 * n_sensors + n :]
        for j in range(n):
            self.need[j] = draw_exp()
        self.spike_neurons = bytearray(_SPIKE_BATCH)  # emit's output, see emit
        self.spike_ticks = array("i", [0] * _SPIKE_BATCH)
        self.params = {}
        self.period_us = period_us
        self.set_params(params)

    def set_params(self, params):
        """Take encoder parameters (names of shared_protocol ENCODER_PARAM_NAMES); ValueError,
        and nothing changed, for an unknown name or a value outside ENCODER_PARAM_RANGES."""
        for name, value in params.items():
            if name not in ENCODER_PARAM_NAMES:
                raise ValueError("unknown encoder parameter %r" % name)
            low, high = ENCODER_PARAM_RANGES[ENCODER_PARAM_NAMES.index(name)]
            if not low <= value <= high:  # also refuses NaN
                raise ValueError("%s must be in %s..%s" % (name, low, high))
        self.params.update(params)
        p = self.params
        k = self.k
        k[_IA0] = int(p["ia_base_hz"] * 256) + _SIGNED
        k[_IA_LEN] = int(p["ia_length_hz_per_mm"] * 256) + _SIGNED
        k[_IA_VEL] = int(p["ia_velocity_gain"] * 256)
        k[_II0] = int(p["ii_base_hz"] * 256) + _SIGNED
        k[_II_LEN] = int(p["ii_length_hz_per_mm"] * 256) + _SIGNED
        k[_FUS_IA] = int(p["fusimotor"] * 50 * 256)
        k[_FUS_II] = int(p["fusimotor"] * 20 * 256)
        k[_EXC] = int(p["excursion_mm"] * 256)
        k[_MAX] = int(p["rate_max_hz"] * 256)
        self.set_period(self.period_us)

    def set_period(self, period_us):
        """Take a new sample interval: the velocity filter's weight and the rate scale."""
        self.period_us = period_us
        tau_us = self.params["velocity_tau_ms"] * 1000
        per_s_q8 = int(256_000_000 / period_us)  # samples per second, Q8
        k = self.k
        k[_ALPHA] = int(4096 * period_us / (tau_us + period_us))
        k[_PER_S_HI] = per_s_q8 >> 8
        k[_PER_S_LO] = per_s_q8 & 255

    def stretch_q8(self, i):
        """Sensor i's last stretch, mm Q8."""
        return self._s[i] - _SIGNED

    def velocity_q8(self, i):
        """Sensor i's filtered stretch velocity, mm/s Q8."""
        return self._v[i] - _SIGNED

    @micropython.viper
    def update(self, lengths, present):
        """A new sample of every sensor: normalised lengths (Q12, an array("i")) where
        present[i] (a bytearray) is 1; sensors with present[i] 0 gave no reading, and their
        afferents fall silent until they are back. Recomputes the rates.

        Bounds (|l| <= 2**13, excursion <= 50 mm, <= 500 samples/s): |s| <= 25600,
        |ds| <= 2**14, |x| = |ds| samples/s < 2**23.1, |x - v| < 2**24.1; the products below
        stay under 2**27."""
        state = ptr32(self._state)  # coefficients and per-sensor state, see _PER_SENSOR
        n = int(state[_N_SENSORS])
        s_at = _PER_SENSOR
        v_at = s_at + n
        live_at = v_at + n
        rate_at = live_at + n
        here = ptr8(present)
        exc = int(state[_EXC])
        per_s_hi = int(state[_PER_S_HI])
        per_s_lo = int(state[_PER_S_LO])
        alpha = int(state[_ALPHA])
        gain = int(state[_IA_VEL])
        top = int(state[_MAX])
        pow06 = ptr16(_POW06)
        for i in range(n):
            if not here[i]:
                state[live_at + i] = 0
                state[rate_at + 2 * i] = 0
                state[rate_at + 2 * i + 1] = 0
                continue
            l_q12 = int(lengths[i])  # signed: through the array itself
            if l_q12 > _L_MAX:
                l_q12 = _L_MAX
            elif l_q12 < 0 - _L_MAX:
                l_q12 = 0 - _L_MAX
            s = (l_q12 * exc) >> 12
            if state[live_at + i]:
                ds = s - (int(state[s_at + i]) - _SIGNED)
                if ds > _DS_MAX:
                    ds = _DS_MAX
                elif ds < 0 - _DS_MAX:
                    ds = 0 - _DS_MAX
                v = int(state[v_at + i]) - _SIGNED
                # x = ds * per_s_q8 >> 8, split; then v += (x - v) * alpha >> 12, split
                x = ds * per_s_hi + ((ds * per_s_lo) >> 8)
                d = x - v
                v += (d >> 12) * alpha + (((d & 4095) * alpha) >> 12)
            else:
                v = 0
                state[live_at + i] = 1
            state[s_at + i] = s + _SIGNED
            state[v_at + i] = v + _SIGNED
            # p = |v| ** 0.6 in Q10: q is |v| in 1/8 mm/s, scaled down by 32 (the result up
            # by 32 ** 0.6 = 8 exactly) until it fits the table
            q = (v if v >= 0 else 0 - v) >> 5
            shift = 0
            while q >= 1024:
                q >>= 5
                shift += 3
            p = int(pow06[q]) << shift
            vel = (p >> 10) * gain + (((p & 1023) * gain) >> 10)  # gain * p >> 10, split
            ia = int(state[_IA0]) - _SIGNED + (((int(state[_IA_LEN]) - _SIGNED) * s) >> 8)
            ia += int(state[_FUS_IA]) + (vel if v >= 0 else 0 - vel)
            ii = int(state[_II0]) - _SIGNED + (((int(state[_II_LEN]) - _SIGNED) * s) >> 8)
            ii += int(state[_FUS_II])
            state[rate_at + 2 * i] = (0 if ia < 0 else (top if ia > top else ia)) >> 4
            state[rate_at + 2 * i + 1] = (0 if ii < 0 else (top if ii > top else ii)) >> 4

    @micropython.viper
    def emit(self, slot_buf, sink) -> int:
        """Draw the spikes of a sample interval, with the current rates, and hand them to
        sink.add_spikes(neurons, ticks, n) (the first n entries of a bytearray and an
        array("i"), in time order per neuron; called once per _SPIKE_BATCH spikes and for
        the rest at the end). Returns the number of spikes. The interval is slot_buf, an
        array("i") laid out as the firmware's Schedule.slot: [tick, sub_us, tick_us,
        period_us, ...], the interval of period_us microseconds from session time
        tick * tick_us + sub_us.

        lam, the interval's intensity, is rate x period split at _US_HZ16_PER_UNIT (exact,
        < 2**22). A spike's place in the interval, used x period // lam, is one product when
        that fits a small int (always at 62 samples/s and faster) and _mul_div's long
        division otherwise: the same integers either way. The next Exp(1) need is
        draw_exp's, inline (a call per spike would cost more than the draw)."""
        slot = ptr32(slot_buf)
        tick = int(slot[0])
        sub_us = int(slot[1])
        tick_us = int(slot[2])
        period = int(slot[3])
        period_hi = period // _US_HZ16_PER_UNIT
        period_lo = period - period_hi * _US_HZ16_PER_UNIT
        lam_exact = _SMALL_INT // period
        state = ptr32(self._state)
        n_sensors = int(state[_N_SENSORS])
        rate_at = _PER_SENSOR + 3 * n_sensors
        need_at = rate_at + 2 * n_sensors
        neurons_out = self.spike_neurons
        ticks_out = self.spike_ticks
        neurons = ptr8(neurons_out)
        ticks = ptr32(ticks_out)
        table = ptr16(_EXP)
        rand = getrandbits
        count = 0
        n = 0
        for j in range(2 * n_sensors):
            rate = int(state[rate_at + j])
            lam = rate * period_hi + (rate * period_lo) // _US_HZ16_PER_UNIT
            if lam <= 0:
                continue
            left = int(state[need_at + j])
            used = 0
            while left <= lam - used:
                used += left
                if lam <= lam_exact:
                    at = used * period // lam
                else:
                    at = int(_mul_div(used, period, lam))
                neurons[n] = j
                ticks[n] = tick + (sub_us + at) // tick_us
                n += 1
                if n == _SPIKE_BATCH:
                    sink.add_spikes(neurons_out, ticks_out, n)
                    count += n
                    n = 0
                u = int(rand(2 * _EXP_BITS))
                i = u >> _EXP_BITS
                a = int(table[i])
                left = a + (((int(table[i + 1]) - a) * (u & _EXP_MASK)) >> _EXP_BITS)
                if left <= 0:
                    left = 1
            state[need_at + j] = left - (lam - used)
        if n:
            sink.add_spikes(neurons_out, ticks_out, n)
        return count + n
