"""CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR.

check("123456789") == 0x29B1. Table-driven, one table lookup per byte, no allocation.
"""

from array import array

from .compat import micropython, ptr8, ptr16

INITIAL = 0xFFFF


def _make_table():
    table = [0] * 256
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table[byte] = crc & 0xFFFF
    return array("H", table)


_TABLE = _make_table()


@micropython.native
def crc16(buf, start=0, end=None, crc=INITIAL):
    """CRC of buf[start:end], continuing from crc (pass a previous result to chain)."""
    return _crc16(buf, start, len(buf) if end is None else end, crc)


@micropython.viper
def _crc16(buf_obj, start: int, end: int, crc: int) -> int:
    buf = ptr8(buf_obj)
    table = ptr16(_TABLE)
    for i in range(start, end):
        crc = ((crc << 8) & 0xFF00) ^ int(table[(crc >> 8) ^ int(buf[i])])
    return crc
