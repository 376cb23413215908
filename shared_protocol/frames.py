"""Frame assembly: header + payload + CRC, COBS-encoded, then the 0x00 delimiter.

    body   = [version << 4 | type] [seq] payload [crc16 lo] [crc16 hi]
    wire   = COBS(body) 0x00

The CRC (CRC-16/CCITT-FALSE) covers the header and the payload. The sender writes the payload
into body[HEADER_SIZE:] of its own preallocated buffer and calls finish_into, so building and
sending a frame allocates nothing.
"""

from . import cobs
from .compat import micropython
from .constants import CRC_SIZE, HEADER_SIZE, MAX_BODY, MAX_PAYLOAD, MAX_WIRE, PROTOCOL_VERSION
from .crc16 import INITIAL, _crc16


def new_body():
    """A body buffer large enough for any frame."""
    return bytearray(MAX_BODY)


def new_wire():
    """A wire buffer large enough for any encoded frame and its delimiter."""
    return bytearray(MAX_WIRE)


@micropython.native
def finish_into(body, payload_len, frame_type, seq, wire, wire_start=0):
    """Complete the frame whose payload is body[HEADER_SIZE:HEADER_SIZE + payload_len];
    write its wire form into wire at wire_start and return the end offset."""
    if payload_len > MAX_PAYLOAD:
        raise ValueError("payload larger than MAX_PAYLOAD")
    body[0] = (PROTOCOL_VERSION << 4) | frame_type
    body[1] = seq & 0xFF
    n = HEADER_SIZE + payload_len
    m = n + CRC_SIZE
    # cobs.encode_into's check (encoded_size_max and the delimiter) inline, and the work of
    # crc16() and cobs.encode_into() called directly: the calls cost more than the checks
    if m > len(body) or wire_start + m + m // 254 + 2 > len(wire):
        raise ValueError("frame buffers too small")
    crc = _crc16(body, 0, n, INITIAL)
    body[n] = crc & 0xFF
    body[n + 1] = crc >> 8
    end = cobs._encode(body, m, wire, wire_start)
    wire[end] = 0
    return end + 1


def build(frame_type, seq, payload):
    """The wire bytes of one frame (host convenience; allocates)."""
    body = new_body()
    body[HEADER_SIZE : HEADER_SIZE + len(payload)] = payload
    wire = new_wire()
    return bytes(wire[: finish_into(body, len(payload), frame_type, seq, wire)])
