"""Payload layouts of HELLO, SESSION, RAW, STATUS, COMMAND and ACK (SPIKES is in spikes.py).

All integers little-endian. pack_* write into a caller's buffer at an offset and return the
end offset; unpack_* read buf[start:end] and raise ValueError for anything malformed,
including trailing bytes, so a receiver never acts on a half-understood payload.
"""

import struct

from .constants import (
    ACK_OK,
    CMD_PING,
    COMMAND_ARG_FORMATS,
    HELLO_FIXED_SIZE,
    HELLO_PARAMETERS_SIZE,
    HELLO_RATE_OFFSET,
    MAX_DEVICE_ID,
    MAX_PAYLOAD,
    MAX_WINDOW_TICKS,
    PROTOCOL_MINOR,
    SESSION_SIZE,
    STATUS_COUNTERS,
    STATUS_FIXED_SIZE,
)
from .crc16 import crc16

_HELLO_FIXED = "<HIIHHB3BIB"  # session .. id length; HELLO_FIXED_SIZE bytes
_SESSION = "<HIIHHIH"  # SESSION_SIZE bytes
_STATUS_FIXED = "<%dIB" % len(STATUS_COUNTERS)
_RAW_HEADER = "<HBB"
_ACK_HEADER = "<BBB"
_PING_REPLY = "<II"


class Hello:
    """Session announcement: clock, window, firmware, sensors and the neuron address map.

    sensors: list of (kind, mux_channel, name); neurons: list of (sensor_index, afferent),
    index = neuron id; raw_channels: list of (sensor_index, quantity, scale), the columns of
    RAW frames, value = int16 * scale.
    """

    def __init__(
        self,
        session,
        now_ticks,
        tick_us,
        window_ticks,
        firmware,
        sample_rate_mhz,
        device_id,
        sensors,
        neurons,
        raw_channels,
        protocol_minor=PROTOCOL_MINOR,
    ):
        self.session = session
        self.now_ticks = now_ticks
        self.tick_us = tick_us
        self.window_ticks = window_ticks
        self.firmware = tuple(firmware)
        self.sample_rate_mhz = sample_rate_mhz
        self.device_id = bytes(device_id)
        self.sensors = list(sensors)
        self.neurons = list(neurons)
        self.raw_channels = list(raw_channels)
        self.protocol_minor = protocol_minor

    @property
    def n_neurons(self):
        return len(self.neurons)

    def __eq__(self, other):
        return isinstance(other, Hello) and self.__dict__ == other.__dict__


def pack_hello(hello, buf, offset):
    h = hello
    struct.pack_into(
        _HELLO_FIXED,
        buf,
        offset,
        h.session,
        h.now_ticks,
        h.tick_us,
        h.window_ticks,
        len(h.neurons),
        h.protocol_minor,
        h.firmware[0],
        h.firmware[1],
        h.firmware[2],
        h.sample_rate_mhz,
        len(h.device_id),
    )
    pos = offset + HELLO_FIXED_SIZE
    buf[pos : pos + len(h.device_id)] = h.device_id
    pos += len(h.device_id)
    buf[pos] = len(h.sensors)
    pos += 1
    for kind, channel, name in h.sensors:
        name = name.encode()
        struct.pack_into("<BBB", buf, pos, kind, channel, len(name))
        pos += 3
        buf[pos : pos + len(name)] = name
        pos += len(name)
    for sensor, afferent in h.neurons:
        buf[pos] = sensor
        buf[pos + 1] = afferent
        pos += 2
    buf[pos] = len(h.raw_channels)
    pos += 1
    for sensor, quantity, scale in h.raw_channels:
        struct.pack_into("<BBf", buf, pos, sensor, quantity, scale)
        pos += 6
    return pos


def _need(pos, n, end):
    if pos + n > end:
        raise ValueError("HELLO truncated")


def unpack_hello(buf, start, end):
    _need(start, HELLO_FIXED_SIZE, end)
    f = struct.unpack_from(_HELLO_FIXED, buf, start)
    session, now_ticks, tick_us, window, n_neurons, minor = f[0], f[1], f[2], f[3], f[4], f[5]
    firmware = (f[6], f[7], f[8])
    sample_rate_mhz, id_len = f[9], f[10]
    if tick_us == 0:
        raise ValueError("HELLO tick length is zero")
    if window == 0 or window > MAX_WINDOW_TICKS:
        raise ValueError("HELLO window out of range")
    if id_len > MAX_DEVICE_ID:
        raise ValueError("HELLO device id too long")
    pos = start + HELLO_FIXED_SIZE
    _need(pos, id_len + 1, end)
    device_id = bytes(buf[pos : pos + id_len])
    pos += id_len
    n_sensors = buf[pos]
    pos += 1
    sensors = []
    for _ in range(n_sensors):
        _need(pos, 3, end)
        kind, channel, name_len = buf[pos], buf[pos + 1], buf[pos + 2]
        pos += 3
        _need(pos, name_len, end)
        sensors.append((kind, channel, bytes(buf[pos : pos + name_len]).decode()))
        pos += name_len
    _need(pos, 2 * n_neurons + 1, end)
    neurons = []
    for _ in range(n_neurons):
        if buf[pos] >= n_sensors:
            raise ValueError("HELLO neuron refers to a missing sensor")
        neurons.append((buf[pos], buf[pos + 1]))
        pos += 2
    n_raw = buf[pos]
    pos += 1
    _need(pos, 6 * n_raw, end)
    raw_channels = []
    for _ in range(n_raw):
        sensor, quantity, scale = struct.unpack_from("<BBf", buf, pos)
        if sensor >= n_sensors:
            raise ValueError("HELLO raw channel refers to a missing sensor")
        raw_channels.append((sensor, quantity, scale))
        pos += 6
    if pos != end:
        raise ValueError("bytes after HELLO")
    return Hello(
        session,
        now_ticks,
        tick_us,
        window,
        firmware,
        sample_rate_mhz,
        device_id,
        sensors,
        neurons,
        raw_channels,
        minor,
    )


def layout_crc(buf, start, end):
    """CRC-16 of a HELLO payload buf[start:end] without the bytes a SESSION frame repeats
    (the parameters before HELLO_PARAMETERS_SIZE and the sample rate): the session's layout,
    which names its sensors, neurons and raw columns (SPEC 2.7)."""
    rate_end = start + HELLO_RATE_OFFSET + 4
    crc = crc16(buf, start + HELLO_PARAMETERS_SIZE, start + HELLO_RATE_OFFSET)
    return crc16(buf, rate_end, end, crc)


def hello_layout_crc(hello):
    buf = bytearray(MAX_PAYLOAD)
    return layout_crc(buf, 0, pack_hello(hello, buf, 0))


class Session:
    """A session's parameters, as its HELLO gives them, and the CRC of that HELLO's layout
    (layout_crc): short enough to survive a noisy line, and all a receiver that holds a
    HELLO with that layout needs to start or follow the session."""

    def __init__(self, session, now_ticks, tick_us, window_ticks, n_neurons, sample_rate_mhz,
                 layout):  # fmt: skip
        self.session = session
        self.now_ticks = now_ticks
        self.tick_us = tick_us
        self.window_ticks = window_ticks
        self.n_neurons = n_neurons
        self.sample_rate_mhz = sample_rate_mhz
        self.layout = layout

    def __eq__(self, other):
        return isinstance(other, Session) and self.__dict__ == other.__dict__


def session_of(hello):
    """The Session that abbreviates a Hello."""
    return Session(hello.session, hello.now_ticks, hello.tick_us, hello.window_ticks,
                   hello.n_neurons, hello.sample_rate_mhz, hello_layout_crc(hello))  # fmt: skip


def hello_from_session(layout_hello, session):
    """The Hello a Session stands for: layout_hello's layout with the session's parameters."""
    h = layout_hello
    return Hello(session.session, session.now_ticks, session.tick_us, session.window_ticks,
                 h.firmware, session.sample_rate_mhz, h.device_id, h.sensors, h.neurons,
                 h.raw_channels, h.protocol_minor)  # fmt: skip


def pack_session(session, buf, offset):
    s = session
    struct.pack_into(_SESSION, buf, offset, s.session, s.now_ticks, s.tick_us,
                     s.window_ticks, s.n_neurons, s.sample_rate_mhz, s.layout)  # fmt: skip
    return offset + SESSION_SIZE


def unpack_session(buf, start, end):
    if end - start != SESSION_SIZE:
        raise ValueError("SESSION length")
    session = Session(*struct.unpack_from(_SESSION, buf, start))
    if session.tick_us == 0:
        raise ValueError("SESSION tick length is zero")
    if session.window_ticks == 0 or session.window_ticks > MAX_WINDOW_TICKS:
        raise ValueError("SESSION window out of range")
    return session


class Status:
    """Device health: the STATUS_COUNTERS (cumulative over the session, now_ticks the clock)
    and each sensor's (state, fault_count)."""

    def __init__(self, sensors=(), **counters):
        for name in STATUS_COUNTERS:
            setattr(self, name, counters.pop(name, 0))
        if counters:
            raise TypeError("unknown STATUS counters")
        self.sensors = list(sensors)

    def __eq__(self, other):
        return isinstance(other, Status) and self.__dict__ == other.__dict__


def pack_status(status, buf, offset):
    values = [getattr(status, name) for name in STATUS_COUNTERS]
    struct.pack_into(_STATUS_FIXED, buf, offset, *values, len(status.sensors))
    pos = offset + STATUS_FIXED_SIZE
    for state, faults in status.sensors:
        struct.pack_into("<BH", buf, pos, state, faults)
        pos += 3
    return pos


def unpack_status(buf, start, end):
    if end - start < STATUS_FIXED_SIZE:
        raise ValueError("STATUS truncated")
    f = struct.unpack_from(_STATUS_FIXED, buf, start)
    n_sensors = f[-1]
    pos = start + STATUS_FIXED_SIZE
    if end - pos != 3 * n_sensors:
        raise ValueError("STATUS length does not match its sensor count")
    sensors = []
    for _ in range(n_sensors):
        sensors.append(struct.unpack_from("<BH", buf, pos))
        pos += 3
    status = Status(sensors)
    for name, value in zip(STATUS_COUNTERS, f):
        setattr(status, name, value)
    return status


def pack_raw(buf, offset, t0, dts, values, n_channels):
    """RAW payload: t0 (u16, low bits of the first sample's tick), then per sample its
    tick offset from t0 (u16) and n_channels int16 values (RAW_MISSING: no reading).
    values is flat, sample-major."""
    n = len(dts)
    struct.pack_into(_RAW_HEADER, buf, offset, t0 & 0xFFFF, n, n_channels)
    pos = offset + 4
    fmt = "<H%dh" % n_channels
    for s in range(n):
        base = s * n_channels
        struct.pack_into(fmt, buf, pos, dts[s], *values[base : base + n_channels])
        pos += 2 + 2 * n_channels
    return pos


def unpack_raw(buf, start, end):
    """Return (t0, dts, values) with values a list of per-sample tuples."""
    if end - start < 4:
        raise ValueError("RAW truncated")
    t0, n, n_channels = struct.unpack_from(_RAW_HEADER, buf, start)
    size = 2 + 2 * n_channels
    pos = start + 4
    if end - pos != n * size:
        raise ValueError("RAW length does not match its sample count")
    fmt = "<H%dh" % n_channels
    dts = []
    values = []
    for _ in range(n):
        row = struct.unpack_from(fmt, buf, pos)
        dts.append(row[0])
        values.append(tuple(row[1:]))
        pos += size
    return t0, dts, values


def pack_command(buf, offset, command, *args):
    fmt = COMMAND_ARG_FORMATS.get(command)
    if fmt is None:
        raise ValueError("unknown command %d" % command)
    buf[offset] = command
    if fmt:
        struct.pack_into(fmt, buf, offset + 1, *args)
        return offset + 1 + struct.calcsize(fmt)
    return offset + 1


def unpack_command(buf, start, end):
    """Return (command, args). Raises ValueError for an unknown command or a wrong length;
    the device answers those with ACK_UNKNOWN_COMMAND / ACK_BAD_ARGUMENT."""
    if end - start < 1:
        raise ValueError("COMMAND empty")
    command = buf[start]
    fmt = COMMAND_ARG_FORMATS.get(command)
    if fmt is None:
        raise ValueError("unknown command %d" % command)
    size = struct.calcsize(fmt) if fmt else 0
    if end - start - 1 != size:
        raise ValueError("COMMAND argument length")
    return command, (struct.unpack_from(fmt, buf, start + 1) if fmt else ())


class Ack:
    """Reply to the COMMAND frame whose sequence number is command_seq. A PING reply also
    carries the ping token and the device clock in microseconds (low 32 bits)."""

    def __init__(self, command_seq, command, result=ACK_OK, token=0, device_us=0):
        self.command_seq = command_seq
        self.command = command
        self.result = result
        self.token = token
        self.device_us = device_us

    def __eq__(self, other):
        return isinstance(other, Ack) and self.__dict__ == other.__dict__


def pack_ack(ack, buf, offset):
    struct.pack_into(_ACK_HEADER, buf, offset, ack.command_seq, ack.command, ack.result)
    if ack.command == CMD_PING and ack.result == ACK_OK:
        struct.pack_into(_PING_REPLY, buf, offset + 3, ack.token, ack.device_us)
        return offset + 11
    return offset + 3


def unpack_ack(buf, start, end):
    if end - start < 3:
        raise ValueError("ACK truncated")
    command_seq, command, result = struct.unpack_from(_ACK_HEADER, buf, start)
    if command == CMD_PING and result == ACK_OK:
        if end - start != 11:
            raise ValueError("PING ACK length")
        token, device_us = struct.unpack_from(_PING_REPLY, buf, start + 3)
        return Ack(command_seq, command, result, token, device_us)
    if end - start != 3:
        raise ValueError("ACK length")
    return Ack(command_seq, command, result)
