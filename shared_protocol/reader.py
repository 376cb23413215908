"""Streaming frame reader: bytes in arbitrary chunks, intact frames out.

Framing only, no meaning (that is session.py). The reader never raises on input: a run
between delimiters that is too long (before or after COBS decoding), not valid COBS, too
short, with a wrong CRC or of another protocol version is counted and dropped, and reading
resumes at the next delimiter. Memory is bounded by MAX_ENCODED whatever arrives.
"""

from . import cobs
from .constants import CRC_SIZE, HEADER_SIZE, MAX_BODY, MAX_ENCODED, PROTOCOL_VERSION
from .crc16 import crc16

_DELIMITER = b"\x00"


class FrameReader:
    """Feed bytes with feed(); each intact frame is passed to handler(type, seq, body, n),
    its payload being body[HEADER_SIZE:HEADER_SIZE + n]. body is reused: copy what you keep.

    Counters: frames_ok, crc_errors, cobs_errors, short_frames, oversize_frames,
    version_errors, resyncs (damaged runs dropped, of any kind), bytes_discarded, and
    pending_bytes (the start of a frame whose delimiter has not arrived yet).
    """

    def __init__(self, handler):
        self.handler = handler
        self._run = bytearray(MAX_ENCODED)
        self._body = bytearray(MAX_ENCODED)
        self._n = 0
        self._oversize = False
        self.frames_ok = 0
        self.crc_errors = 0
        self.cobs_errors = 0
        self.short_frames = 0
        self.oversize_frames = 0
        self.version_errors = 0
        self.resyncs = 0
        self.bytes_discarded = 0

    def counters(self):
        return {
            "frames_ok": self.frames_ok,
            "crc_errors": self.crc_errors,
            "cobs_errors": self.cobs_errors,
            "short_frames": self.short_frames,
            "oversize_frames": self.oversize_frames,
            "version_errors": self.version_errors,
            "resyncs": self.resyncs,
            "bytes_discarded": self.bytes_discarded,
            "pending_bytes": self._n,
        }

    def feed(self, data, n=-1):
        """Consume the first n bytes of data (bytes or bytearray; n -1: all of them), so that
        a reader's fixed buffer needs no slicing."""
        i = 0
        if n < 0:
            n = len(data)
        while i < n:
            j = data.find(_DELIMITER, i, n)
            end = n if j < 0 else j
            if end > i:
                self._append(data, i, end)
            if j < 0:
                return
            self._end_of_frame()
            i = j + 1

    def _append(self, data, start, end):
        if self._oversize:
            self.bytes_discarded += end - start
            return
        room = MAX_ENCODED - self._n
        if end - start > room:
            self._oversize = True
            self.bytes_discarded += self._n + end - start
            self._n = 0
            return
        self._run[self._n : self._n + end - start] = data[start:end]
        self._n += end - start

    def _reject(self, nbytes):
        self.resyncs += 1
        self.bytes_discarded += nbytes

    def _end_of_frame(self):
        n = self._n
        self._n = 0
        if self._oversize:
            self._oversize = False
            self.oversize_frames += 1
            self.resyncs += 1
            return
        if n == 0:
            return  # idle delimiter
        size = cobs.decode_into(self._run, 0, n, self._body)
        if size < 0:
            self.cobs_errors += 1
            self._reject(n)
            return
        if size < HEADER_SIZE + CRC_SIZE:
            self.short_frames += 1
            self._reject(n)
            return
        if size > MAX_BODY:
            self.oversize_frames += 1
            self._reject(n)
            return
        body = self._body
        end = size - CRC_SIZE
        if crc16(body, 0, end) != (body[end] | (body[end + 1] << 8)):
            self.crc_errors += 1
            self._reject(n)
            return
        if (body[0] >> 4) != PROTOCOL_VERSION:
            self.version_errors += 1
            self._reject(n)
            return
        self.frames_ok += 1
        self.handler(body[0] & 0x0F, body[1], body, end - HEADER_SIZE)
