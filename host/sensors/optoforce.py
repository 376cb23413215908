"""The OptoForce / OnRobot OMD DAQ of the fingertip sensors, over USB-CDC serial.

Wire format (from the public drivers, docs/references.md [optoforce]). 8N1; the DAQ is USB CDC, the
drivers open it at 1,000,000 baud. Every multi-byte field is big-endian.

Data frame, DAQ -> host:

    offset  size  field
    0       4     header, which also gives the layout:
                    AA 07 08 0A  1 sensor, 3 axes  Fx Fy Fz                        16 bytes
                    AA 07 08 1C  4 sensors, 3 axes Fx1 Fy1 Fz1 ... Fx4 Fy4 Fz4     34 bytes
                    AA 07 08 10  1 sensor, 6 axes  Fx Fy Fz Tx Ty Tz               22 bytes
    4       2     u16 sample counter (wraps at 2**16)
    6       2     u16 status word (below)
    8       2n    int16 axes, raw counts
    8+2n    2     u16 checksum: 16-bit sum of every preceding byte, header included

Config command, host -> DAQ, 9 bytes:

    AA 00 32 03 speed filter zero ckH ckL    ck = sum of the 7 preceding bytes
                                             (= 223 + speed + filter + zero)
    speed   period code in ms: 0 stop, 1 = 1000 Hz, 3 = 333 Hz, 10 = 100 Hz, 33 = 30 Hz,
            100 = 10 Hz
    filter  DAQ low-pass: 0 none, 1 500 Hz, 2 150 Hz, 3 50 Hz, 4 15 Hz, 5 5 Hz, 6 1.5 Hz
    zero    255 tare (the DAQ subtracts the reading of that moment), 0 untare. Every config
            command sets it: re-sending 255 re-tares at the current reading.

Config reply, DAQ -> host, 7 bytes: `AA 00 50 01 err ckH ckL`, ck = sum of the 5 preceding
bytes; err 0 is success.

Status word: bits 15..13 DAQ error (1 DAQ, 2 communication); bits 12..10 sensor error flags
(1 not detected, 2 failure, 4 temperature); bits 9..4 overload of Fx Fy Fz Tx Ty Tz (bit 9
is Fx, bit 4 is Tz); bit 3 several sensors in error; bits 2..0 the number of the faulty
sensor.

Forces: F [N] = counts / sensitivity, the sensitivity in counts per newton for each axis of
each sensor. The real values come from each sensor's calibration report (they differ per
axis and per sensor); the default is the OMD-20-SE-40N's nominal 16037 counts at 40 N.

The sample counter is taken to advance by one per frame sent: a frame whose counter is not
the previous one + 1 (mod 2**16) counts as a gap (frames lost on the way, or the DAQ
restarted).
"""

import struct
import threading
import time
from dataclasses import dataclass

import numpy as np
import serial

from ..layout import AXES, FINGERTIPS
from ..link.serial_link import ReaderThread, StreamProtocol, open_serial
from . import SensorError, SensorReader, scale_array
from .scanner import SyncScanner

__all__ = [
    "SensorError",
    "OptoForceDAQ",
    "OptoForceParser",
    "ForceSample",
    "RawFrame",
    "Config",
    "ConfigReply",
    "Status",
    "FrameFormat",
    "build_config",
    "parse_config",
    "decode_status",
    "counts_to_newton",
]

DEFAULT_BAUD = 1_000_000
SYNC = 0xAA

# Speed codes: the sample period in ms.
SPEED_STOP = 0
SPEED_1000_HZ = 1
SPEED_333_HZ = 3  # the fingertips' rate (layout.FINGERTIP_RATE_HZ, 350 in the paper)
SPEED_100_HZ = 10  # the DAQ's power-on default
SPEED_30_HZ = 33
SPEED_10_HZ = 100

# Filter codes: the DAQ's low-pass cut-off.
FILTER_NONE = 0
FILTER_500_HZ = 1
FILTER_150_HZ = 2
FILTER_50_HZ = 3
FILTER_15_HZ = 4  # the DAQ's power-on default
FILTER_5_HZ = 5
FILTER_1_5_HZ = 6
FILTER_CUTOFF_HZ = {1: 500.0, 2: 150.0, 3: 50.0, 4: 15.0, 5: 5.0, 6: 1.5}

ZERO_TARE = 255
ZERO_UNTARE = 0

CONFIG_HEADER = b"\xaa\x00\x32\x03"
CONFIG_LENGTH = 9
REPLY_HEADER = b"\xaa\x00\x50\x01"
REPLY_LENGTH = 7

# OMD-20-SE-40N nominal sensitivity: 16037 counts at 40 N (about 400 counts/N).
DEFAULT_SENSITIVITY = 16037 / 40.0

OVERLOAD_AXES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")  # status bits 9..4


@dataclass(frozen=True)
class FrameFormat:
    header: bytes
    n_sensors: int
    n_axes: int

    @property
    def length(self):
        return 4 + 2 + 2 + 2 * self.n_sensors * self.n_axes + 2


FORMAT_1X3 = FrameFormat(b"\xaa\x07\x08\x0a", 1, 3)
FORMAT_4X3 = FrameFormat(b"\xaa\x07\x08\x1c", 4, 3)
FORMAT_1X6 = FrameFormat(b"\xaa\x07\x08\x10", 1, 6)
FORMATS = {f.header: f for f in (FORMAT_1X3, FORMAT_4X3, FORMAT_1X6)}
_LENGTHS = {**{h: f.length for h, f in FORMATS.items()}, REPLY_HEADER: REPLY_LENGTH}


def checksum(data):
    """The DAQ's checksum: the 16-bit sum of the bytes."""
    return sum(data) & 0xFFFF


def rate_hz(speed):
    """Frames per second of a speed code (0: stopped)."""
    return 0.0 if speed == 0 else 1000.0 / speed


# --- config command and reply -------------------------------------------------------------


def build_config(speed=SPEED_333_HZ, filter_code=FILTER_150_HZ, zero=ZERO_UNTARE):
    """The 9-byte config command. Raises ValueError on a code the DAQ does not have."""
    if not (isinstance(speed, int) and 0 <= speed <= 255):
        raise ValueError("OptoForce speed code must be an integer 0..255, not %r" % (speed,))
    if filter_code not in range(7):
        raise ValueError("OptoForce filter code must be 0..6, not %r" % (filter_code,))
    if zero not in (ZERO_TARE, ZERO_UNTARE):
        raise ValueError("OptoForce zero must be 255 (tare) or 0 (untare), not %r" % (zero,))
    body = CONFIG_HEADER + bytes((speed, filter_code, zero))
    return body + struct.pack(">H", checksum(body))


@dataclass(frozen=True)
class Config:
    speed: int
    filter_code: int
    zero: int


def parse_config(command):
    """The Config of a 9-byte config command, or None if it is not a valid one."""
    if len(command) != CONFIG_LENGTH or command[:4] != CONFIG_HEADER:
        return None
    if checksum(command[:7]) != struct.unpack_from(">H", command, 7)[0]:
        return None
    return Config(command[4], command[5], command[6])


def build_reply(error=0):
    """The DAQ's 7-byte reply to a config command."""
    body = REPLY_HEADER + bytes((error,))
    return body + struct.pack(">H", checksum(body))


@dataclass(frozen=True)
class ConfigReply:
    error: int  # 0: the DAQ accepted the config

    @property
    def ok(self):
        return self.error == 0


# --- status word ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Status:
    word: int
    daq_error: int  # 0 none, 1 DAQ, 2 communication
    sensor_error: int  # flags: 1 not detected, 2 failure, 4 temperature
    overload: tuple  # names of the overloaded axes, of OVERLOAD_AXES
    several_sensors: bool  # more than one sensor in error
    faulty_sensor: int  # number of the faulty sensor

    @property
    def ok(self):
        return self.word == 0


def decode_status(word):
    return Status(
        word=word,
        daq_error=(word >> 13) & 0x7,
        sensor_error=(word >> 10) & 0x7,
        overload=tuple(name for k, name in enumerate(OVERLOAD_AXES) if word & (1 << (9 - k))),
        several_sensors=bool(word & 0x8),
        faulty_sensor=word & 0x7,
    )


def encode_status(daq_error=0, sensor_error=0, overload=(), several_sensors=False, sensor=0):
    """The status word of its fields (the inverse of decode_status)."""
    word = (daq_error & 7) << 13 | (sensor_error & 7) << 10 | (8 if several_sensors else 0)
    for name in overload:
        word |= 1 << (9 - OVERLOAD_AXES.index(name))
    return word | (sensor & 7)


# --- frames --------------------------------------------------------------------------------


@dataclass(frozen=True)
class RawFrame:
    format: FrameFormat
    counter: int
    status: int
    counts: np.ndarray  # int16, (n_sensors, n_axes)
    raw: bytes  # the frame as received, checksum included


def build_frame(fmt, counter, status, counts):
    """The bytes of a data frame (the DAQ's side; used by the emulator and the tests)."""
    values = np.asarray(counts, dtype=np.int64).reshape(-1)
    if values.size != fmt.n_sensors * fmt.n_axes:
        raise ValueError(
            "a %s frame holds %d values, not %d"
            % (fmt.header.hex(" "), fmt.n_sensors * fmt.n_axes, values.size)
        )
    if values.size and not (-32768 <= values.min() and values.max() <= 32767):
        raise ValueError("OptoForce axis counts must fit int16, not %r" % (values.tolist(),))
    body = fmt.header + struct.pack(
        ">HH%dh" % values.size, counter & 0xFFFF, status & 0xFFFF, *values.tolist()
    )
    return body + struct.pack(">H", checksum(body))


class OptoForceParser(SyncScanner):
    """The DAQ's byte stream in, frames out: `feed(chunk)` returns the RawFrame and
    ConfigReply objects completed by the chunk, whatever its size and split points.

    Resynchronisation (scanner.py): a frame starts only at a 0xAA followed by a known
    header. An unknown header, or a frame whose checksum does not match, costs one byte, and
    the search goes on from the next 0xAA, so a frame starting inside a damaged one is still
    found. It never raises, and holds at most one frame's worth of bytes between calls.

    Counters: frames_ok, checksum_errors, bad_headers (a 0xAA that starts no known header),
    bytes_discarded (bytes not part of any good frame), counter_gaps, replies (config
    replies received), reply_errors (of which err != 0).
    """

    COUNTERS = (
        "frames_ok",
        "checksum_errors",
        "bad_headers",
        "bytes_discarded",
        "counter_gaps",
        "replies",
        "reply_errors",
    )

    SYNC = bytes((SYNC,))  # the module's 0xAA, as the bytes the scan looks for

    def __init__(self):
        super().__init__()
        self._last_counter = None

    def _examine(self, buf, pos):
        header = bytes(buf[pos : pos + 4])
        length = _LENGTHS.get(header)
        if length is None:
            if len(header) < 4 and any(h.startswith(header) for h in _LENGTHS):
                return None  # a header still arriving
            return 0, "bad_headers"
        if len(buf) - pos < length:
            return None  # the frame is still arriving
        frame = bytes(buf[pos : pos + length])
        if checksum(frame[:-2]) != struct.unpack_from(">H", frame, length - 2)[0]:
            return 0, "checksum_errors"
        return length, self._decode(header, frame)

    def _decode(self, header, frame):
        if header == REPLY_HEADER:
            self.replies += 1
            if frame[4]:
                self.reply_errors += 1
            return ConfigReply(frame[4])
        fmt = FORMATS[header]
        n = fmt.n_sensors * fmt.n_axes
        counter, status, *axes = struct.unpack_from(">HH%dh" % n, frame, 4)
        if self._last_counter is not None and counter != (self._last_counter + 1) & 0xFFFF:
            self.counter_gaps += 1
        self._last_counter = counter
        self.frames_ok += 1
        counts = np.array(axes, dtype=np.int16).reshape(fmt.n_sensors, fmt.n_axes)
        return RawFrame(fmt, counter, status, counts, frame)


# --- units ---------------------------------------------------------------------------------


def counts_to_newton(counts, sensitivity):
    """Raw counts (n_sensors, 3) to newtons, with `sensitivity` in counts per N."""
    counts = np.asarray(counts, dtype=float)
    return counts / scale_array(sensitivity, *counts.shape, "sensitivity")


# --- the driver ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ForceSample:
    host_time_s: float  # when its bytes arrived (the driver's clock, time.monotonic)
    counter: int  # the DAQ's sample counter
    status: Status
    forces: np.ndarray  # N, (n_sensors, 3), sensors in the DAQ's channel order
    torques: np.ndarray | None  # N m, (1, 3): 6-axis frames, given torque_sensitivity
    counts: np.ndarray  # the raw counts, (n_sensors, n_axes)


class OptoForceDAQ(SensorReader):
    """The DAQ on a serial port: configures it and delivers ForceSample objects.

    `sensors` names the DAQ's channels in order (the hand's FINGERTIPS); a frame with
    another number of sensors is counted (format_mismatch) and skipped. `sensitivity` is in
    counts per N: a number, one per axis, or (n_sensors, 3) from the calibration reports.
    Samples go to `on_sample(sample)` in the reader thread if given (which must not call
    configure(): the reply it waits for is read by that thread), else to `samples()`.

    The DAQ streams from power-on at its own settings, so the first samples may predate the
    config (start() waits for its reply; `last_reply` keeps it).

    An unplugged DAQ (a read or write error) sets `lost` and counts in read_errors /
    write_errors; the reader stops, nothing is raised. Reopen with a new OptoForceDAQ.
    """

    def __init__(
        self,
        port,
        baud=DEFAULT_BAUD,
        speed=SPEED_333_HZ,
        filter_code=FILTER_150_HZ,  # below the 333 Hz stream's Nyquist, keeps fast contacts
        tare=False,
        sensors=FINGERTIPS,
        sensitivity=DEFAULT_SENSITIVITY,
        torque_sensitivity=None,
        on_sample=None,
        queue_size=4096,
        clock=time.monotonic,
    ):
        build_config(speed, filter_code)  # a bad code is a ValueError now, not in start()
        self.port = port
        self.baud = baud
        self.speed = speed
        self.filter_code = filter_code
        self.tared = bool(tare)
        self.sensors = tuple(sensors)
        self.sensitivity = scale_array(sensitivity, len(self.sensors), len(AXES), "sensitivity")
        self.torque_sensitivity = None
        if torque_sensitivity is not None:
            self.torque_sensitivity = scale_array(torque_sensitivity, 1, 3, "torque_sensitivity")
        super().__init__(on_sample, queue_size, clock)
        self.parser = OptoForceParser()
        self.last_reply = None
        self.format_mismatch = 0
        self.write_errors = 0
        self.config_unanswered = 0
        self._reply_seen = threading.Condition(self._lock)

    # --- lifecycle -----------------------------------------------------------------------

    def start(self):
        """Open the port (SensorError if it cannot be), start reading, send the config."""
        link = open_serial(self.port, self.baud, "OptoForce DAQ")
        self._thread = ReaderThread(link, lambda: StreamProtocol(self._on_bytes, self._on_lost))
        self._thread.start()
        self.configure()
        return self

    # --- to the DAQ ----------------------------------------------------------------------

    def configure(self, speed=None, filter_code=None, tare=None, timeout_s=0.5):
        """Send a config command (None keeps the current setting; tare=True re-tares at the
        current reading, False removes the tare) and wait up to `timeout_s` for the reply.
        Returns the ConfigReply, or None if none came (counted in config_unanswered)."""
        speed = self.speed if speed is None else speed
        filter_code = self.filter_code if filter_code is None else filter_code
        tare = self.tared if tare is None else bool(tare)
        command = build_config(speed, filter_code, ZERO_TARE if tare else ZERO_UNTARE)
        self.speed, self.filter_code, self.tared = speed, filter_code, tare
        with self._lock:
            replies = self.parser.replies
        if not self._write(command):
            return None
        with self._reply_seen:
            if not self._reply_seen.wait_for(lambda: self.parser.replies > replies, timeout_s):
                self.config_unanswered += 1
                return None
            return self.last_reply

    def tare(self, timeout_s=0.5):
        """Zero the sensors at their current reading (the DAQ subtracts it from then on)."""
        return self.configure(tare=True, timeout_s=timeout_s)

    def untare(self, timeout_s=0.5):
        return self.configure(tare=False, timeout_s=timeout_s)

    def _write(self, data):
        thread = self._thread
        if thread is None or self.lost:
            return False
        try:
            thread.write(data)
            return True
        except (serial.SerialException, OSError):
            self.write_errors += 1
            self._lost.set()
            return False

    # --- from the DAQ (reader thread) ----------------------------------------------------

    def _on_bytes(self, data):
        arrival = self.clock()
        with self._lock:
            items = self.parser.feed(data)
            for item in items:
                if isinstance(item, ConfigReply):
                    self.last_reply = item
                    self._reply_seen.notify_all()
        for item in items:
            if isinstance(item, RawFrame):
                sample = self.convert(item, arrival)
                if sample is not None:
                    self.delivery.put(sample)

    def convert(self, frame, host_time_s):
        """The ForceSample of a RawFrame; None (counted in format_mismatch) if the frame has
        another number of sensors than `sensors`."""
        if frame.format.n_sensors != len(self.sensors):
            self.format_mismatch += 1
            return None
        torques = None
        if frame.format.n_axes == 6 and self.torque_sensitivity is not None:
            torques = frame.counts[:, 3:] / self.torque_sensitivity
        forces = frame.counts[:, :3] / self.sensitivity
        return ForceSample(
            host_time_s, frame.counter, decode_status(frame.status), forces, torques, frame.counts
        )

    # --- to consumers: samples(), counters() (SensorReader) --------------------------------

    def counters(self):
        c = super().counters()
        c.update(
            format_mismatch=self.format_mismatch,
            config_unanswered=self.config_unanswered,
            write_errors=self.write_errors,
        )
        return c
