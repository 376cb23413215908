"""Frame assembly: header + payload + CRC, COBS-encoded, then the 0x00 delimiter.

    body   = [version << 4 | type] [seq] payload [crc16 lo] [crc16 hi]
    wire   = COBS(body) 0x00

The CRC (CRC-16/CCITT-FALSE) covers the header and the payload. The sender writes the payload
into body[HEADER_SIZE:] of its own preallocated buffer and calls finish_into, so building and
sending a frame allocates nothing.
"""

from . import cobs
from .compat import micropython, ptr8
from .constants import CRC_SIZE, HEADER_SIZE, MAX_BODY, MAX_PAYLOAD, MAX_WIRE, PROTOCOL_VERSION
from .crc16 import INITIAL, _crc16


def new_body():
    """A body buffer large enough for any frame."""
    return bytearray(MAX_BODY)


def new_wire():
    """A wire buffer large enough for any encoded frame and its delimiter."""
    return bytearray(MAX_WIRE)


@micropython.viper
def finish_into(body_buf, payload_len: int, frame_type: int, seq: int, wire_buf) -> int:
    """Complete the frame whose payload is body[HEADER_SIZE:HEADER_SIZE + payload_len]
    (body a new_body() buffer); write its wire form at the start of wire (a new_wire()
    buffer: every frame fits) and return its length."""
    if payload_len > int(MAX_PAYLOAD) or payload_len < 0:
        raise ValueError("payload larger than MAX_PAYLOAD")
    n = int(HEADER_SIZE) + payload_len  # imported names are objects in viper code
    body = ptr8(body_buf)
    body[0] = (int(PROTOCOL_VERSION) << 4) | frame_type
    body[1] = seq & 0xFF
    # the work of crc16() and cobs.encode_into(), called directly: their checks (the
    # buffers' sizes) hold for these buffers, and cost more than the work
    crc = int(_crc16(body_buf, 0, n, INITIAL))
    body[n] = crc & 0xFF
    body[n + 1] = (crc >> 8) & 0xFF
    end = int(cobs._encode(body_buf, n + int(CRC_SIZE), wire_buf, 0))
    ptr8(wire_buf)[end] = 0
    return end + 1


def build(frame_type, seq, payload):
    """The wire bytes of one frame (host convenience; allocates)."""
    body = new_body()
    body[HEADER_SIZE : HEADER_SIZE + len(payload)] = payload
    wire = new_wire()
    return bytes(wire[: finish_into(body, len(payload), frame_type, seq, wire)])
