"""The serial cable of the simulated hand: two pseudo-terminals joined by a relay thread.

The firmware opens `device_path` (as its UART), the host receiver opens `host_path` with
pyserial, as it would /dev/ttyUSB0. The relay paces bytes at the baud rate (10 bits per byte,
8N1), damages them as the fault plan says (bit errors, lost bytes), and keeps the clean
device -> host stream, the ground truth of what the firmware sent. Like a UART without flow
control it never waits for a side that does not read (a firmware being reset, a stopped
host): what does not fit that side's buffer is lost, and counted in bytes_overrun.
"""

import os
import select
import threading
import time
import tty

import numpy as np


class SerialLine:
    def __init__(self, baud=921600, ber=0.0, drop=0.0, host_ber=0.0, seed=0):
        self.baud = baud
        self.ber = ber
        self.drop = drop
        self.host_ber = host_ber
        self.rng = np.random.default_rng(seed)
        self.clean = bytearray()  # every byte the device wrote
        self.delivered = bytearray()  # every byte the host was handed (damaged)
        self.bits_flipped = 0
        self.bytes_dropped = 0
        self.bytes_overrun = 0  # bytes a side did not read in time (its buffer was full)
        self._device_master, self._device_slave = os.openpty()
        self._host_master, self._host_slave = os.openpty()
        for fd in (self._device_slave, self._host_slave):
            tty.setraw(fd)  # no echo, no line editing: a byte pipe
        for fd in (self._device_master, self._host_master):
            os.set_blocking(fd, False)
        self.device_path = os.ttyname(self._device_slave)
        self.host_path = os.ttyname(self._host_slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._relay, name="hil-serial-line", daemon=True)
        self._lock = threading.Lock()

    def start(self):
        self._thread.start()
        return self

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self._device_master, self._device_slave, self._host_master, self._host_slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def clean_bytes(self):
        with self._lock:
            return bytes(self.clean)

    def delivered_bytes(self):
        with self._lock:
            return bytes(self.delivered)

    def _damage(self, data, ber, drop):
        data = np.frombuffer(data, dtype=np.uint8).copy()
        if ber:
            n_flips = self.rng.binomial(data.size * 8, ber)
            if n_flips:
                bits = self.rng.integers(0, data.size * 8, n_flips)
                np.bitwise_xor.at(data, bits // 8, (1 << (bits % 8)).astype(np.uint8))
                self.bits_flipped += int(n_flips)
        if drop:
            keep = self.rng.random(data.size) >= drop
            self.bytes_dropped += int(data.size - keep.sum())
            data = data[keep]
        return data.tobytes()

    def _write(self, fd, data):
        """Write what the side's buffer takes; the rest is lost. Returns the bytes written."""
        try:
            written = os.write(fd, data)
        except OSError:  # BlockingIOError: the buffer is full
            written = 0
        self.bytes_overrun += len(data) - written
        return written

    def _relay(self):
        byte_time = 10.0 / self.baud
        free_at = time.monotonic()  # when the device -> host line is idle again
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._device_master, self._host_master], [], [], 0.05)
            except (OSError, ValueError):
                return
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue  # the firmware closed its end (a reset): the line stays
                if fd == self._device_master:
                    with self._lock:
                        self.clean.extend(data)
                    free_at = max(free_at, time.monotonic()) + len(data) * byte_time
                    delay = free_at - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    out = self._damage(data, self.ber, self.drop)
                    written = self._write(self._host_master, out)
                    with self._lock:
                        self.delivered.extend(out[:written])
                else:
                    self._write(self._device_master, self._damage(data, self.host_ber, 0.0))
