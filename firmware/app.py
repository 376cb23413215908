"""The hand's proprioception device: sample the stretch sensors on a drift-free grid, encode
them into muscle-spindle spikes, stream frames, obey the host's commands.

One cooperative loop; per sample slot: read every sensor (a faulted one is skipped and
retried with back-off), update the spindle rates, draw the slot's spikes into the open
windows, send the windows that closed, and the RAW frame when raw output is on. Between
slots: host commands, STATUS and SESSION every second, HELLO (with a SESSION) every ten
seconds, the watchdog.
Everything the slot touches is preallocated: the steady state allocates nothing.
"""

import json
import os
import random
import struct
import time
from array import array

import machine
import micropython

from drivers.tca9548a import TCA9548A
from link import open_link
from schedule import Schedule
from sensors import FingerBank, build_fingers
from shared_protocol import messages
from shared_protocol.compat import ptr32
from shared_protocol.constants import (
    ACK_BAD_ARGUMENT,
    ACK_OK,
    ACK_UNKNOWN_COMMAND,
    AFFERENT_IA,
    AFFERENT_II,
    CMD_ENCODER_PARAM,
    CMD_HELLO,
    CMD_PING,
    CMD_RAW,
    CMD_RESET,
    CMD_SAMPLE_RATE,
    CMD_SEED,
    CMD_START,
    CMD_STATUS,
    CMD_STOP,
    COMMAND,
    ENCODER_PARAM_NAMES,
    HEADER_SIZE,
)
from shared_protocol.reader import FrameReader
from shared_protocol.sender import FrameSender
from spindle import SpindleEncoder
from windows import WindowRing

RAW_SAMPLES_PER_FRAME = 3  # 20 ms at 150 Hz
MIN_SAMPLE_RATE_MHZ = 1_000
SENSOR_MAX_RATE_MHZ = 500_000  # the Bend Labs sensor's fastest rate
BUS_SHARE = 2  # the sensors' bus time may fill at most 1/2 of a sample slot
STEP_SHARE_PERCENT = 75  # and a measured sample step at most 3/4 of it


def load_calibration(config, path="calibration.json"):
    """{sensor name: (rest, full)} of the config, with calibration.json's entries over it.
    An entry that is not two raw readings (ints in -32768..32767, rest != full) is left
    out: the sample loop's fixed-point length assumes readings of that range."""
    calibration = dict(config.CALIBRATION)
    try:
        with open(path) as f:
            for name, entry in json.load(f).items():
                if _is_calibration(entry):
                    calibration[name] = (entry[0], entry[1])
    except (OSError, ValueError, AttributeError):
        pass  # no file, or a broken one: the config's values stand
    return calibration


def _is_calibration(entry):
    if not isinstance(entry, list) or len(entry) != 2:
        return False
    for value in entry:
        if not isinstance(value, int) or not -32768 <= value <= 32767:
            return False
    return entry[0] != entry[1]


class Device:
    def __init__(self, config):
        self.config = config
        seed = config.SEED if config.SEED is not None else _urandom_u32()
        random.seed(seed)
        self.link = open_link(config)
        self.sender = FrameSender(self.link.write)
        self.reader = FrameReader(self._on_frame)
        self._rx = bytearray(64)
        self.i2c = machine.I2C(
            config.I2C_ID,
            scl=machine.Pin(config.I2C_SCL_PIN),
            sda=machine.Pin(config.I2C_SDA_PIN),
            freq=config.I2C_FREQ_HZ,
        )
        self.mux = TCA9548A(self.i2c, config.MUX_ADDRESS)
        self.fingers = build_fingers(config, self.i2c, load_calibration(config))
        self.bank = FingerBank(self.fingers, self.mux)
        n = len(self.fingers)
        # The fastest rate this hand can hold: the sensors' own limit, and the bus busy for
        # at most 1/BUS_SHARE of the slot (the rest is the encoder's, the link's and the
        # commands'). A faster configured rate is held at this one (HELLO says which).
        self.bus_us = sum(f.bus_us(self.mux, config.I2C_FREQ_HZ) for f in self.fingers)
        self.max_rate_mhz = min(
            SENSOR_MAX_RATE_MHZ, 1_000_000_000 // (BUS_SHARE * max(self.bus_us, 1))
        )
        rate_mhz = min(max(config.SAMPLE_RATE_MHZ, MIN_SAMPLE_RATE_MHZ), self.max_rate_mhz)
        self.schedule = Schedule(rate_mhz, config.TICK_US)
        self.rate_hz = rate_mhz // 1000  # for the sensors' own rate setting
        self.encoder = SpindleEncoder(n, config.SPINDLE, self.schedule.period_us)
        self.lengths = array("i", [0] * n)  # each sample's normalised lengths, Q12
        self.present = bytearray(n)  # 1 where the sensor answered
        spike_log = open(config.SPIKE_LOG_PATH, "wb") if config.SPIKE_LOG_PATH else None
        self.windows = WindowRing(
            2 * n, config.WINDOW_TICKS, self._window_depth(), self.sender, spike_log
        )
        self.status = messages.Status([(0, 0)] * n)
        self.session = _urandom_u32() & 0xFFFF
        # The session's SESSION frame (protocol 1.1): 26 bytes on the wire that a noisy line
        # lets through where the long HELLO rarely gets through; with the layout of a HELLO
        # it saw before the reset, a receiver follows the new session from it.
        self.session_frame = messages.Session(
            self.session, 0, config.TICK_US, config.WINDOW_TICKS, 2 * n, rate_mhz, 0
        )
        self.streaming = config.AUTOSTART
        self.raw_on = config.RAW_AT_START
        columns = sum(len(f.raw_columns()) for f in self.fingers)
        self.raw_columns = columns
        self.raw_values = array("h", [0] * (columns * RAW_SAMPLES_PER_FRAME))
        self.raw_dts = array("H", [0] * RAW_SAMPLES_PER_FRAME)
        self.raw_count = 0
        self.raw_t0 = 0
        self.wdt = machine.WDT(timeout=config.WATCHDOG_MS)
        self.bus_failures = 0
        # The longest sample step (reads, encoder, frames) in this STATUS interval and in
        # the one before: what this board really spends, whatever an estimate says.
        self.step_peak_us = 0
        self._step_last_us = 0
        self.step_recent_us = 0

    def _window_depth(self):
        window_us = self.config.WINDOW_TICKS * self.config.TICK_US
        return self.encoder.period_us // window_us + 2

    # --- frames out -------------------------------------------------------------------

    def hello(self):
        c = self.config
        sensors = [(f.kind, f.channel, f.name) for f in self.fingers]
        neurons = []
        raw = []
        for f in self.fingers:
            neurons.append((f.index, AFFERENT_IA))
            neurons.append((f.index, AFFERENT_II))
            for quantity, scale in f.raw_columns():
                raw.append((f.index, quantity, scale))
        return messages.Hello(
            self.session,
            self.schedule.tick,
            c.TICK_US,
            c.WINDOW_TICKS,
            c.FIRMWARE_VERSION,
            self.schedule.rate_mhz,
            machine.unique_id(),
            sensors,
            neurons,
            raw,
        )

    def announce(self):
        """The session's HELLO, then its SESSION frame."""
        self.sender.send_hello(self.hello())
        self.send_session()

    def send_session(self):
        s = self.session_frame
        s.now_ticks = self.schedule.tick & 0xFFFFFFFF
        s.sample_rate_mhz = self.schedule.rate_mhz
        self.sender.send_session(s)

    def send_status(self):
        s = self.status
        s.now_ticks = self.schedule.tick & 0xFFFFFFFF
        s.samples = self.schedule.slots - s.missed_samples
        s.spikes = self.windows.spikes
        s.spikes_dropped = self.windows.dropped
        s.frames = self.sender.frames_sent
        s.queue_overflows = self.sender.overflows
        s.sensors = [(f.state, f.faults) for f in self.fingers]
        self.sender.send_status(s)

    def _send_raw_sample(self):
        if self.raw_count == 0:
            self.raw_t0 = self.schedule.tick
        at = self.raw_count * self.raw_columns
        for f in self.fingers:
            at = f.raw_values(self.raw_values, at)
        self.raw_dts[self.raw_count] = self.schedule.tick - self.raw_t0
        self.raw_count += 1
        if self.raw_count == RAW_SAMPLES_PER_FRAME:
            self.sender.send_raw(self.raw_t0, self.raw_dts, self.raw_values, self.raw_columns)
            self.raw_count = 0

    # --- commands in ------------------------------------------------------------------

    def _on_frame(self, frame_type, seq, body, n):
        if frame_type != COMMAND:
            return
        try:
            command, args = messages.unpack_command(body, HEADER_SIZE, HEADER_SIZE + n)
        except ValueError:
            self._ack(seq, body[HEADER_SIZE] if n else 0, ACK_UNKNOWN_COMMAND)
            return
        result = self._obey(seq, command, args)
        if result is not None:
            self._ack(seq, command, result)

    def _ack(self, seq, command, result):
        self.sender.send_ack(messages.Ack(seq, command, result))

    def _obey(self, seq, command, args):
        """Carry out a command; return the ACK result, or None when the reply was sent."""
        if command == CMD_PING:
            now = self.schedule.session_us(time.ticks_us()) & 0xFFFFFFFF
            self.sender.send_ack(messages.Ack(seq, command, ACK_OK, args[0], now))
            return None
        if command == CMD_START:
            if not self.streaming:
                self.windows.restart(self.schedule.tick)
                self.streaming = True
        elif command == CMD_STOP:
            self.streaming = False
        elif command == CMD_RAW:
            self.raw_on = bool(args[0])
            self.raw_count = 0
        elif command == CMD_SAMPLE_RATE:
            if not self.can_hold(args[0]):
                return ACK_BAD_ARGUMENT
            self._set_rate(args[0])
        elif command == CMD_ENCODER_PARAM:
            if args[0] >= len(ENCODER_PARAM_NAMES):
                return ACK_BAD_ARGUMENT
            try:
                self.encoder.set_params({ENCODER_PARAM_NAMES[args[0]]: args[1]})
            except ValueError:  # outside ENCODER_PARAM_RANGES, or NaN
                return ACK_BAD_ARGUMENT
        elif command == CMD_HELLO:
            self.announce()
        elif command == CMD_STATUS:
            self.send_status()
        elif command == CMD_SEED:
            random.seed(args[0])
        elif command == CMD_RESET:
            self._ack(seq, command, ACK_OK)
            time.sleep_ms(20)  # let the ACK leave
            machine.reset()
        return ACK_OK

    def can_hold(self, rate_mhz):
        """True for a rate inside the sensors' and the bus's limit (max_rate_mhz) whose slot
        the sample steps measured lately fill to at most STEP_SHARE_PERCENT."""
        if not MIN_SAMPLE_RATE_MHZ <= rate_mhz <= self.max_rate_mhz:
            return False
        slot_us = 1_000_000_000 // rate_mhz
        return self.step_recent_us * 100 <= STEP_SHARE_PERCENT * slot_us

    def _set_rate(self, rate_mhz):
        self.schedule.set_rate(rate_mhz)
        self.rate_hz = rate_mhz // 1000
        self.encoder.set_period(self.schedule.period_us)
        depth = self._window_depth()
        if depth > self.windows.depth:
            n = 2 * len(self.fingers)
            self.windows = WindowRing(
                n, self.config.WINDOW_TICKS, depth, self.sender, self.windows.spike_log
            )
            self.windows.restart(self.schedule.tick)
        self.announce()

    # --- the sample slot --------------------------------------------------------------

    def use_bus(self, i2c):
        """Put the mux and every sensor on another bus (a test's, a benchmark's)."""
        self.i2c = i2c
        self.bank.use_bus(i2c)

    def _recover_bus(self):
        """Every sensor failing at once is the bus, not the sensors: clock SCL nine times
        to make a slave that holds SDA low let go, then start the I2C peripheral again."""
        c = self.config
        scl = machine.Pin(c.I2C_SCL_PIN, machine.Pin.OPEN_DRAIN, value=1)
        for _ in range(9):
            scl.value(0)
            time.sleep_us(5)
            scl.value(1)
            time.sleep_us(5)
        self.i2c.init(
            scl=machine.Pin(c.I2C_SCL_PIN), sda=machine.Pin(c.I2C_SDA_PIN), freq=c.I2C_FREQ_HZ
        )

    @micropython.native
    def slot(self):
        """The work of one due slot; skips (and counts) slots the loop was too late for,
        carrying the spike trains through them at the last rates."""
        schedule = self.schedule
        slot = schedule.slot
        while schedule.late_us(time.ticks_us()) >= slot[3]:  # late by a whole period
            self.step(0)
            self.status.missed_samples += 1
        self.step(1)

    @micropython.viper
    def step(self, read: int):
        """A sample slot's work, when streaming: read the sensors and update the spindle
        rates (unless read is 0: a slot skipped, its spikes at the last rates), draw the
        slot's spikes, send the windows that close before the next slot. Then move on to
        the next slot. One method, so that the slot costs few calls."""
        s = self.schedule
        if self.streaming:
            if read:
                lengths = self.lengths
                present = self.present
                answered = int(self.bank.sample(lengths, present, self.rate_hz))
                self.encoder.update(lengths, present)
                if answered == 0:
                    self._bus_failed()
                elif self.bus_failures:
                    self.bus_failures = 0
                if self.raw_on:
                    self._send_raw_sample()
            slot = s.slot
            windows = self.windows
            self.encoder.emit(slot, windows)
            end = int(ptr32(slot)[4])  # the tick the slot ends in (Schedule.slot)
            if end >= int(windows.next_close):  # a window ends in this slot
                windows.flush_before(end)
        s.advance()

    def _bus_failed(self):
        """No sensor answered: every 50th time in a row, try to free the bus."""
        self.bus_failures += 1
        if self.bus_failures % 50 == 1:
            self._recover_bus()

    @micropython.native
    def timed_slot(self):
        """slot(), keeping the longest one of this STATUS interval in step_peak_us."""
        start_us = time.ticks_us()
        self.slot()
        step_us = time.ticks_diff(time.ticks_us(), start_us)
        if step_us > self.step_peak_us:
            self.step_peak_us = step_us

    def roll_step_peak(self):
        """At each STATUS: step_recent_us, the longest step of this interval and the last."""
        self.step_recent_us = max(self.step_peak_us, self._step_last_us)
        self._step_last_us = self.step_peak_us
        self.step_peak_us = 0

    # --- the loop -----------------------------------------------------------------------

    def run(self):
        now_ms = time.ticks_ms()
        rate_hz = self.schedule.rate_mhz // 1000
        for f in self.fingers:
            f.begin(self.mux, rate_hz, now_ms)
        self.bank.refresh()  # a sensor that failed its begin() waits for its back-off
        self.link.write(b"\x00", 1)  # end whatever partial frame the line holds
        self.announce()
        self.schedule.due_us = time.ticks_us()
        if self.windows.spike_log is not None:
            # Debug log header: session id and the device clock at session time 0.
            header = bytearray(b"NHSL" + bytes(6))
            struct.pack_into("<HI", header, 4, self.session, self.schedule.due_us & 0xFFFFFFFF)
            self.windows.spike_log.write(header)
        status_at = hello_at = boot_ms = time.ticks_ms()
        boot_hellos = [250, 1000]  # repeat the session's HELLO soon, in case it was lost
        while True:
            self.wdt.feed()
            if self.schedule.late_us(time.ticks_us()) >= 0:
                self.timed_slot()
            n = self.link.read_into(self._rx)
            if n:
                self.reader.feed(self._rx, n)
                self.status.rx_errors = self.reader.crc_errors + self.reader.cobs_errors
            now_ms = time.ticks_ms()
            if time.ticks_diff(now_ms, status_at) >= self.config.STATUS_INTERVAL_MS:
                status_at = now_ms
                self.send_status()
                self.send_session()
                self.roll_step_peak()
            if time.ticks_diff(now_ms, hello_at) >= self.config.HELLO_INTERVAL_MS:
                hello_at = now_ms
                self.announce()
            if boot_hellos and time.ticks_diff(now_ms, boot_ms) >= boot_hellos[0]:
                boot_hellos.pop(0)
                self.announce()
            wait = -self.schedule.late_us(time.ticks_us())
            if wait > 1200:
                # Short naps: a command (a ping above all) waits at most a millisecond.
                time.sleep_us(min(wait - 1000, 1000))


def _urandom_u32():
    b = os.urandom(4)
    return b[0] | (b[1] << 8) | (b[2] << 16) | ((b[3] & 0x3F) << 24)


def main():
    import config

    Device(config).run()
