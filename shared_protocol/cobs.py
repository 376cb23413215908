"""Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999).

Removes every 0x00 from a frame body so that 0x00 can delimit frames. The body is cut at
each zero; each piece is sent as a code byte (piece length + 1) followed by the piece, and a
piece longer than 254 bytes is cut into 254-byte blocks with code 0xFF, which carry no implied
zero. The zero implied by the last piece is the frame delimiter itself. Overhead: one byte per
254 bytes of body, at least one.
"""

from .compat import micropython, ptr8


def encoded_size_max(n):
    """Largest COBS encoding of an n-byte body (without the delimiter)."""
    return n + n // 254 + 1


@micropython.native
def encode_into(src, n, dst, dst_start=0):
    """COBS-encode src[0:n] into dst at dst_start; return the end offset in dst.

    No delimiter is written. dst must hold encoded_size_max(n) bytes from dst_start.
    """
    if n > len(src) or dst_start + encoded_size_max(n) > len(dst):
        raise ValueError("COBS buffers too small")
    return _encode(src, n, dst, dst_start)


@micropython.viper
def _encode(src_obj, n: int, dst_obj, dst_start: int) -> int:
    src = ptr8(src_obj)
    dst = ptr8(dst_obj)
    code_at = dst_start
    out = dst_start + 1
    code = 1
    for i in range(n):
        byte = int(src[i])
        if byte:
            dst[out] = byte
            out += 1
            code += 1
            if code == 0xFF and i + 1 < n:
                dst[code_at] = 0xFF
                code_at = out
                out += 1
                code = 1
        else:
            dst[code_at] = code
            code_at = out
            out += 1
            code = 1
    dst[code_at] = code
    return out


def decode_into(src, start, end, dst):
    """Decode the COBS block src[start:end] (no delimiter) into dst.

    Return the decoded length, or -1 if the block is not valid COBS (a zero byte, or a code
    byte pointing past the end). dst must hold end - start bytes.
    """
    i = start
    out = 0
    while i < end:
        code = src[i]
        if code == 0:
            return -1
        block_end = i + code
        if block_end > end:
            return -1
        i += 1
        while i < block_end:
            byte = src[i]
            if byte == 0:
                return -1
            dst[out] = byte
            out += 1
            i += 1
        if code != 0xFF and i < end:
            dst[out] = 0
            out += 1
    return out
