"""The host receiver: the device's serial stream in, spikes on the host clock out.

A pyserial reader thread (serial.threaded.ReaderThread) feeds a protocol object that does the
framing (shared_protocol FrameReader) and the meaning (SessionDecoder); spikes go to a
bounded queue that consumers read with `batches()` or get through a callback. A second
thread keeps the link alive: it handshakes (asks for a HELLO, sends START), pings for clock
alignment, and when the port fails (the board reset or was unplugged) closes it, reopens it
when it comes back and handshakes again. Nothing a device sends can crash it; everything
lost is counted. With `record`, every byte read is also appended to a log file, flushed
after each read of the port (so a killed process loses nothing it read), which
`neurohand decode` reads back.
"""

import threading
import time
from dataclasses import dataclass, field

import numpy as np
import serial

from shared_protocol import frames, messages
from shared_protocol.constants import (
    ACK_OK,
    CMD_HELLO,
    CMD_PING,
    CMD_RAW,
    CMD_START,
    COMMAND,
    RAW_MISSING,
)  # fmt: skip
from shared_protocol.reader import FrameReader
from shared_protocol.session import SessionDecoder

from ..atomicfile import WriteError
from .clock import ClockAlignment
from .serial_link import Delivery, ReaderThread, StreamProtocol

DEFAULT_BAUD = 921600
HELLO_BACKOFF_FIRST_S = 0.1  # asking again for a lost session: at once, then doubling
HELLO_BACKOFF_MAX_S = 2.0
# Until a connection's first session arrives, ask this often: on a clean line the boot HELLO
# or the first answer ends it at once; on a line that lets one HELLO in 17 through (bit
# error rate 1e-3 and one byte in 100 dropped), 50 asks in 5 s get one through 19 times in 20.
HELLO_ASK_INTERVAL_S = 0.1
# A device that has stopped reading (a stalled USB stack) must not hang the host: a write
# that waits longer counts as a lost port, which is closed and opened again.
WRITE_TIMEOUT_S = 1.0


@dataclass
class SpikeBatch:
    """The spikes of one SPIKES frame (one window; possibly none)."""

    session: int  # index of the session since the receiver started
    session_id: int  # the device's session id (HELLO)
    window_tick: int  # first tick of the window
    window_ticks: int
    neuron: np.ndarray  # neuron ids of that session's address map
    tick: np.ndarray  # device ticks (session clock)
    device_s: np.ndarray  # device session time in seconds
    host_s: np.ndarray | None  # the same on the host's time.monotonic() clock, once aligned
    window_host_s: float | None  # the window's start on the host clock, once aligned
    arrival_s: float  # host time the frame arrived


@dataclass
class RawBatch:
    """The samples of one RAW frame: HELLO's raw columns, value = int16 x scale (NaN where
    the device had no reading)."""

    session: int
    tick: np.ndarray  # device ticks of the samples
    values: np.ndarray  # float64 (samples, columns), in the columns' units
    host_s: np.ndarray | None  # sample times on the host clock, once aligned


@dataclass
class ReceiverStats:
    connects: int = 0
    disconnects: int = 0
    resets: int = 0  # new sessions after the first: the device restarted
    last_status: object = None
    status_at_s: float = 0.0
    sensors: dict = field(default_factory=dict)  # sensor name -> (state, faults) last reported
    faulted: set = field(default_factory=set)  # sensors ever reported with faults


class Receiver:
    def __init__(
        self,
        port,
        baud=DEFAULT_BAUD,
        record=None,
        on_batch=None,
        ping_interval_s=0.5,
        on_raw=None,  # given: asks each session for RAW frames and hands them over
        queue_size=4096,
        clock=time.monotonic,
    ):
        self.port = port
        self.baud = baud
        self.ping_interval_s = ping_interval_s
        self.clock = clock
        self.stats = ReceiverStats()
        self.alignment = ClockAlignment()
        self.hello = None
        self._record_path = record
        self._record = open(record, "ab") if record else None
        self.record_error = None  # WriteError: the log could not be written (a full disk)
        self._delivery = Delivery(on_batch, queue_size)
        self._on_raw = on_raw
        self._decoder = SessionDecoder(self)
        self._reader = FrameReader(self._decoder.frame)
        self._lock = threading.Lock()  # decoder state vs. stats() from other threads
        self._thread = None
        self._serial = None
        self._stop = threading.Event()
        self._lost = threading.Event()
        self._start_needed = threading.Event()
        self._hello_since_connect = threading.Event()  # handshake done on this connection
        self._hello_retry_at = 0.0
        self._hello_backoff_s = HELLO_BACKOFF_FIRST_S
        self._keeper = None
        self._command_seq = 0
        self._pings = {}  # token -> host send time
        self._token = 0
        self._arrival = 0.0

    # --- lifecycle ---------------------------------------------------------------------

    def start(self):
        self._keeper = threading.Thread(target=self._keep_alive, name="neurohand-link", daemon=True)
        self._keeper.start()
        return self

    def close(self):
        self._stop.set()
        if self._keeper is not None:
            self._keeper.join(timeout=5)
        self._close_port()
        self._close_record()

    def _close_record(self):
        record, self._record = self._record, None
        if record is not None:
            try:
                record.close()
            except OSError:  # what could not be flushed is what record_error reports
                pass

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    def _open_port(self):
        port = serial.serial_for_url(
            self.port, baudrate=self.baud, timeout=0.05, write_timeout=WRITE_TIMEOUT_S
        )
        self._serial = port
        self._thread = ReaderThread(
            port, lambda: StreamProtocol(self._on_bytes, self._on_connection_lost)
        )
        self._lost.clear()
        self._hello_since_connect.clear()
        self._thread.start()
        self.stats.connects += 1

    def _close_port(self):
        thread, self._thread = self._thread, None
        if thread is not None:
            try:
                thread.close()
            except Exception:  # the port may already be gone; closing must not fail
                pass
        self._serial = None

    def _keep_alive(self):
        next_ping = 0.0
        next_hello = 0.0
        unplaced_seen = 0
        while not self._stop.is_set():
            if self._thread is None:
                try:
                    self._open_port()
                except (serial.SerialException, OSError):
                    self._stop.wait(0.5)
                    continue
                self._write_raw(b"\x00")
                next_hello = 0.0
            if self._lost.is_set():
                self.stats.disconnects += 1
                self._close_port()
                continue
            now = self.clock()
            if self._start_needed.is_set():
                self._start_needed.clear()
                if self._on_raw is not None:  # a session starts with RAW off
                    self.command(CMD_RAW, 1)
                self.command(CMD_START)
                next_ping = now
            if not self._hello_since_connect.is_set() and now >= next_hello:
                self.command(CMD_HELLO)
                next_hello = now + HELLO_ASK_INTERVAL_S
            # Spikes it cannot place (a reset whose HELLO was lost, or no HELLO yet): ask
            # for the session at once, then with a doubling back-off, not only the device's
            # own repeat ten seconds later.
            unplaced = self._decoder.spike_frames_without_session
            if unplaced != unplaced_seen and now >= self._hello_retry_at:
                unplaced_seen = unplaced
                self.command(CMD_HELLO)
                self._hello_retry_at = now + self._hello_backoff_s
                self._hello_backoff_s = min(2 * self._hello_backoff_s, HELLO_BACKOFF_MAX_S)
            if self.hello is not None and now >= next_ping:
                self.ping()
                next_ping = now + self.ping_interval_s
            self._stop.wait(0.02)

    # --- to the device -------------------------------------------------------------------

    def _write_raw(self, data):
        thread = self._thread
        if thread is None:
            return False
        try:
            thread.write(data)
            return True
        except (serial.SerialException, OSError):
            self._lost.set()
            return False

    def command(self, command, *args):
        """Send a COMMAND frame; returns its sequence number (the ACK names it)."""
        buf = bytearray(16)
        end = messages.pack_command(buf, 0, command, *args)
        with self._lock:
            seq = self._command_seq
            self._command_seq = (seq + 1) & 0xFF
        self._write_raw(frames.build(COMMAND, seq, bytes(buf[:end])))
        return seq

    def ping(self):
        self._token = (self._token + 1) & 0xFFFFFFFF
        self._pings[self._token] = self.clock()
        if len(self._pings) > 64:
            self._pings.pop(next(iter(self._pings)))
        self.command(CMD_PING, self._token)

    # --- from the device (reader thread) ----------------------------------------------

    def _on_bytes(self, data):
        self._arrival = self.clock()
        if self._record is not None:
            try:
                self._record.write(data)
                self._record.flush()  # every read reaches the file: a kill loses at most this one
            except OSError as error:  # recording stops; receiving goes on, and says why
                self.record_error = WriteError.of(self._record_path, error)
                self._close_record()
        with self._lock:
            self._reader.feed(data)

    def _on_connection_lost(self, exc):
        self._lost.set()

    def on_hello(self, hello, new_session):
        self._hello_since_connect.set()
        self._hello_backoff_s = HELLO_BACKOFF_FIRST_S
        if new_session:
            if self.hello is not None:
                self.stats.resets += 1
            self.alignment.reset()
            self._pings.clear()
        self.hello = hello
        if new_session:
            self._start_needed.set()  # the link thread sends START (never the reader thread)

    def on_status(self, status):
        self.stats.last_status = status
        self.stats.status_at_s = self._arrival
        if self.hello is not None:
            self.alignment.add_status(self._arrival, status.now_ticks * self.hello.tick_us)
            for health, (_, _, name) in zip(status.sensors, self.hello.sensors):
                self.stats.sensors[name] = tuple(health)
                if health[1]:
                    self.stats.faulted.add(name)

    def on_ack(self, ack):
        if ack.command == CMD_PING and ack.result == ACK_OK:
            sent = self._pings.pop(ack.token, None)
            if sent is not None:
                device_us = self._unwrap_us(ack.device_us)
                self.alignment.add_ping(sent, self._arrival, device_us)

    def _unwrap_us(self, device_us):
        """Ping replies carry the low 32 bits of session microseconds; the session tick
        count (known to the decoder) says which 2**32 period they are in."""
        hello = self.hello
        now_us = self._decoder.tick * hello.tick_us
        base = now_us - (now_us % (1 << 32))
        candidates = np.array([base - (1 << 32), base, base + (1 << 32)]) + device_us
        return int(candidates[np.argmin(np.abs(candidates - now_us))])

    def on_spikes(self, session_index, window_tick, neurons, ticks):
        hello = self.hello
        tick = np.asarray(ticks, dtype=np.int64)
        device_us = tick * hello.tick_us
        aligned = self.alignment.ready
        batch = SpikeBatch(
            session_index,
            hello.session,
            window_tick,
            hello.window_ticks,
            np.asarray(neurons, dtype=np.int32),
            tick,
            device_us * 1e-6,
            self.alignment.to_host(device_us) if aligned else None,
            float(self.alignment.to_host(window_tick * hello.tick_us)) if aligned else None,
            self._arrival,
        )
        self._delivery.put(batch)

    def on_raw(self, session_index, ticks, values):
        if self._on_raw is None or self.hello is None:
            return
        hello = self.hello
        tick = np.asarray(ticks, dtype=np.int64)
        scale = np.array([c[2] for c in hello.raw_channels], dtype=np.float64)
        raw = np.asarray(values, dtype=np.float64).reshape(len(tick), len(scale))
        out = np.where(raw == RAW_MISSING, np.nan, raw * scale)
        host = self.alignment.to_host(tick * hello.tick_us) if self.alignment.ready else None
        try:
            self._on_raw(RawBatch(session_index, tick, out, host))
        except Exception:  # a consumer's bug must not stop the reader
            self._delivery.callback_errors += 1

    # --- to consumers --------------------------------------------------------------------

    def batches(self, timeout=None):
        """Yield SpikeBatch objects as they arrive, until close() (or `timeout` s of quiet)."""
        return self._delivery.iterate(self._stop.is_set, timeout)

    def counters(self):
        """Framing and session counters, and the receiver's own."""
        with self._lock:
            c = self._reader.counters()
            c.update(self._decoder.counters())
        s = self.stats
        c.update(
            connects=s.connects,
            disconnects=s.disconnects,
            resets=s.resets,
            batches_dropped=self._delivery.dropped,
            consumer_errors=self._delivery.callback_errors,
        )
        return c
