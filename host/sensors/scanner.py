"""What the sensors' byte-stream parsers share: counters, and the scan that finds frames in a
stream by their sync bytes and resynchronises after damage (framing kept apart from what a
frame means, which each parser decodes).

    feed(chunk)   appends the chunk and, from the start of the buffer: finds the next sync
                  (the bytes before it are discarded and counted), and asks the parser to
                  examine the candidate frame that starts there. Its verdict:
                      None             still arriving: wait for more bytes
                      (0, counter)     not a frame: counter += 1, one byte is discarded and
                                       the search goes on from the next byte, so a frame
                                       that starts inside a damaged one is still found
                      (length, item)   a frame of length bytes; item is returned (None:
                                       consumed, not returned)
                  Returns the items the chunk completed, whatever its size and split points.
                  Never raises; holds at most one frame's worth of bytes between calls (and
                  the start of a sync split across chunks).
"""


class Counted:
    """Integer counters named by COUNTERS, all 0 at first; counters() is a dict of them."""

    COUNTERS = ()

    def __init__(self):
        for name in self.COUNTERS:
            setattr(self, name, 0)

    def counters(self):
        return {name: getattr(self, name) for name in self.COUNTERS}

    def _count(self, name, n=1):
        setattr(self, name, getattr(self, name) + n)


class SyncScanner(Counted):
    """A parser of frames that start with SYNC (bytes); subclasses define _examine(buf, pos)
    (the module docstring) and count "bytes_discarded" among their COUNTERS."""

    SYNC = b""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._buf = bytearray()

    def feed(self, data):
        buf = self._buf
        buf += data
        out = []
        pos = 0
        while True:
            start = buf.find(self.SYNC, pos)
            if start < 0:  # all discarded but the start of a sync the next chunk may finish
                start = max(pos, len(buf) - self._partial_sync(buf))
                self.bytes_discarded += start - pos
                pos = start
                break
            self.bytes_discarded += start - pos
            pos = start
            verdict = self._examine(buf, pos)
            if verdict is None:
                break
            length, what = verdict
            if length == 0:
                self._count(what)
                self.bytes_discarded += 1
                pos += 1
                continue
            pos += length
            if what is not None:
                out.append(what)
        del buf[:pos]
        return out

    def _partial_sync(self, buf):
        """How many bytes at the end of buf are the start of a sync."""
        for k in range(len(self.SYNC) - 1, 0, -1):
            if buf.endswith(self.SYNC[:k]):
                return k
        return 0
