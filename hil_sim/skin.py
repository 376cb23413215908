"""Emulated palm skin cells behind the host adapter: the adapter packets of
neurohand.sensors.skin (which documents every byte), sent on delta, over a pseudo-terminal or
as UDP datagrams to an address on this machine.

    skin = EmulatedSkin({1: cell_source, 2: ...}).start()            # over a pty: skin.port
    skin = EmulatedSkin(sources, transport="udp", udp_address=reader.udp_address).start()

A cell's source is one of two kinds:
- a callable source(t) -> (forces N (3,), acceleration g (3,), temperatures C (2,)) at device
  time t (s since start()): every 1 / rate_hz s the cell samples it and quantises it to the
  packet's counts, and sends a packet only when one count changed by more than its threshold
  since the cell's last packet, or when `heartbeat_ms` have passed since then;
- a `Replay` of samples the cell already sent (a simulated trial's skin stream, which went
  through the same send-on-delta where it was made, or a recording): each goes out as one
  packet at its own time, quantised, and is not decided on again. Sampling an event stream a
  second time, on another clock, would hold each value up to a period and re-decide it on
  rounded values: a chain no real cell has.
`tick(t)` sends what is due at one instant (the thread calls it; tests may too).

Faults, for the next packet(s): "bad_crc" (the CRC off by one), "truncated" (the packet cut
short), "bad_header" (an unknown version), "bad_cell" (an extra, well-formed packet from
cell `bad_cell_id`, by default the broadcast id, invalid as a source). A damaged packet still
counts as sent for send-on-delta and uses its cell's sequence number. `sent_log()` is every
packet the cells sent (over a pty that nobody reads, the adapter drops whole packets:
`pty.dropped`), with its device time and fault: the ground truth to compare against.
"""

import collections
import socket
import time
from dataclasses import dataclass

import numpy as np

from neurohand.layout import SKIN_ACCELERATIONS, SKIN_FORCES, SKIN_RATE_HZ, SKIN_TEMPERATURES
from neurohand.sensors import scale_array
from neurohand.sensors.skin import (
    ACCEL_G_PER_COUNT,
    BROADCAST_ID,
    DEFAULT_FORCE_COUNTS_PER_N,
    MAX_CELL_ID,
    TEMP_C_PER_COUNT,
    VERSION,
    SkinPacket,
    encode_packet,
)

from .emulator import Emulator
from .optoforce import DevicePty
from .send_on_delta import SendOnDelta

FAULTS = ("bad_crc", "truncated", "bad_header", "bad_cell")
TRANSPORTS = ("pty", "udp")


@dataclass(frozen=True)
class Thresholds:
    """Send-on-delta thresholds, in physical units."""

    force_n: float = 0.02
    accel_g: float = 0.05
    temp_c: float = 0.1


HEARTBEAT_S = 0.1  # a cell that sees no change sends its values this often


@dataclass(frozen=True)
class SentPacket:
    packet: SkinPacket
    t: float  # device time, s since start()
    fault: str | None  # the fault it went out with, None if intact


def thresholds_in_counts(thresholds, counts_per_n):
    """The send-on-delta thresholds of a cell, in its packet's counts: (8,) forces,
    accelerations, temperatures; counts_per_n a scalar or one per force sensor."""
    force = np.broadcast_to(thresholds.force_n * np.asarray(counts_per_n, float), SKIN_FORCES)
    return np.concatenate(
        [
            force,
            np.full(SKIN_ACCELERATIONS, thresholds.accel_g / ACCEL_G_PER_COUNT),
            np.full(SKIN_TEMPERATURES, thresholds.temp_c / TEMP_C_PER_COUNT),
        ]
    )


@dataclass(frozen=True)
class Replay:
    """A cell's sent samples: times (n,) ascending, device s; values (n, 8) 3 forces N,
    3 accelerations g, 2 temperatures C."""

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        if len(self.times) != len(self.values) or np.any(np.diff(self.times) < 0):
            raise ValueError("a skin Replay needs one ascending time per row of values")


HEARTBEAT_SLACK_S = 1e-9  # the device clock is a float sum of periods: its rounding


def to_counts(values, counts_per_n=DEFAULT_FORCE_COUNTS_PER_N):
    """Samples (..., 8) in physical units (3 forces N, 3 accelerations g, 2 temperatures C)
    as the adapter packet's int64 counts, rounded and held to the fields' ranges."""
    values = np.asarray(values, dtype=np.float64)
    f, a = SKIN_FORCES, SKIN_FORCES + SKIN_ACCELERATIONS
    force = np.clip(np.rint(values[..., :f] * counts_per_n), 0, 0xFFFF)
    acc = np.clip(np.rint(values[..., f:a] / ACCEL_G_PER_COUNT), -32768, 32767)
    temp = np.clip(np.rint(values[..., a:] / TEMP_C_PER_COUNT), -32768, 32767)
    return np.concatenate([force, acc, temp], axis=-1).astype(np.int64)


def from_counts(counts, counts_per_n=DEFAULT_FORCE_COUNTS_PER_N):
    """Packet counts (..., 8) in physical units, as the host's reader converts them
    (neurohand.sensors.skin.to_physical)."""
    counts = np.asarray(counts, dtype=np.float64)
    f, a = SKIN_FORCES, SKIN_FORCES + SKIN_ACCELERATIONS
    return np.concatenate([counts[..., :f] / counts_per_n, counts[..., f:a] * ACCEL_G_PER_COUNT,
                           counts[..., a:] * TEMP_C_PER_COUNT], axis=-1)  # fmt: skip


def cell_rule(thresholds=Thresholds(), counts_per_n=DEFAULT_FORCE_COUNTS_PER_N,
              heartbeat_s=HEARTBEAT_S):  # fmt: skip
    """A cell's send-on-delta rule (send_on_delta.py) on its packet counts and device clock."""
    return SendOnDelta(thresholds_in_counts(thresholds, counts_per_n), heartbeat_s,
                       HEARTBEAT_SLACK_S)  # fmt: skip


class _Cell:
    def __init__(self, cell_id, source, counts_per_n, thresholds, heartbeat_s):
        self.cell_id = cell_id
        self.source = source
        self.counts_per_n = counts_per_n
        self.rule = cell_rule(thresholds, counts_per_n, heartbeat_s)
        self.seq = 0
        self.replay = source if isinstance(source, Replay) else None
        self.replayed = 0  # of the replay's samples, how many went out

    def next_replay_s(self):
        """Device time of the replay's next sample (inf after the last, or if no replay)."""
        if self.replay is None or self.replayed >= len(self.replay.times):
            return float("inf")
        return float(self.replay.times[self.replayed])

    def counts(self, t):
        """The source at t as the packet's counts: forces, accelerations, temperatures."""
        return to_counts(np.concatenate(self.source(t)), self.counts_per_n)


class EmulatedSkin(Emulator):
    FAULTS = FAULTS
    KIND = "skin"

    def __init__(
        self,
        sources,
        transport="pty",
        udp_address=None,
        rate_hz=SKIN_RATE_HZ,
        force_counts_per_n=DEFAULT_FORCE_COUNTS_PER_N,
        thresholds=Thresholds(),
        heartbeat_ms=HEARTBEAT_S * 1e3,
        bad_cell_id=BROADCAST_ID,
        seed=0,
        history=100_000,
        clock=time.monotonic,
    ):
        if transport not in TRANSPORTS:
            raise ValueError("transport must be one of %s, not %r" % (TRANSPORTS, transport))
        if transport == "udp" and udp_address is None:
            raise ValueError("a UDP skin needs udp_address, the (host, port) it sends to")
        if not sources or not all(callable(s) or isinstance(s, Replay) for s in sources.values()):
            raise ValueError("sources must map each cell id to a callable source(t) or a Replay")
        bad = [c for c in sources if not (isinstance(c, int) and 0 <= c <= MAX_CELL_ID)]
        if bad:
            raise ValueError("skin cell ids must be 0..%d, not %r" % (MAX_CELL_ID, bad))
        scale = scale_array(force_counts_per_n, len(sources), SKIN_FORCES, "force_counts_per_n")
        self.thresholds = thresholds
        self.heartbeat_s = heartbeat_ms * 1e-3
        self.cells = [
            _Cell(c, s, scale[k], thresholds, self.heartbeat_s)
            for k, (c, s) in enumerate(sources.items())
        ]
        self.period_s = 1.0 / rate_hz
        self.bad_cell_id = bad_cell_id
        super().__init__(clock, history)
        self.rng = np.random.default_rng(seed)
        self.send_errors = 0
        self.transport = transport
        self.udp_address = udp_address
        self.pty = DevicePty() if transport == "pty" else None
        self.port = self.pty.path if self.pty is not None else None
        self._socket = (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if transport == "udp" else None
        )

    # --- lifecycle -----------------------------------------------------------------------

    def _release(self):
        if self.pty is not None:
            self.pty.close()
        if self._socket is not None:
            self._socket.close()

    # --- the cells -----------------------------------------------------------------------

    def tick(self, t, sample=True):
        """The messages (bytes) sent at device time t, faults applied: first a stray packet
        for each pending "bad_cell", then the packets that are due: the replayed samples up to
        t (each stamped with its own time) and, if `sample`, one per sampled cell that is
        due."""
        with self._lock:
            strays = self._faults.count("bad_cell")
            self._faults = collections.deque(f for f in self._faults if f != "bad_cell")
        stray = SkinPacket(self.bad_cell_id, 0, _stamp(t), (0, 0, 0), (0, 0, 0), (0, 0))
        out = [self._message(stray, t, "bad_cell") for _ in range(strays)]
        for cell in self.cells:
            if cell.replay is not None:
                while cell.next_replay_s() <= t:
                    at = cell.next_replay_s()
                    counts = to_counts(cell.replay.values[cell.replayed], cell.counts_per_n)
                    cell.replayed += 1
                    out.append(self._packet(cell, at, counts))
                continue
            if not sample:
                continue
            counts = cell.counts(t)
            if cell.rule.due(t, counts):
                cell.rule.sent(t, counts)
                out.append(self._packet(cell, t, counts))
        return out

    def _packet(self, cell, t, counts):
        """The message of a cell's packet of `counts` at device time t (the next fault on it)."""
        f, a = SKIN_FORCES, SKIN_FORCES + SKIN_ACCELERATIONS
        packet = SkinPacket(
            cell.cell_id, cell.seq, _stamp(t), tuple(counts[:f].tolist()),
            tuple(counts[f:a].tolist()), tuple(counts[a:].tolist()),
        )  # fmt: skip
        cell.seq = (cell.seq + 1) & 0xFF
        with self._lock:
            fault = self._faults.popleft() if self._faults else None
        return self._message(packet, t, fault)

    def _message(self, packet, t, fault):
        """The bytes of a packet, damaged as `fault` says; logged in `sent`."""
        data = encode_packet(packet)
        if fault == "bad_crc":
            crc = (int.from_bytes(data[-2:], "little") + 1) & 0xFFFF
            data = data[:-2] + crc.to_bytes(2, "little")
        elif fault == "truncated":
            data = data[: int(self.rng.integers(4, len(data)))]
        elif fault == "bad_header":
            data = data[:2] + bytes(((VERSION + 1) & 0xFF,)) + data[3:]
        with self._lock:
            self.sent.append(SentPacket(packet, t, fault))
            if fault is not None:
                self.faults_sent[fault] += 1
        return data

    # --- the adapter ---------------------------------------------------------------------

    def _send(self, message):
        if self.pty is not None:
            self.pty.send(message)
            return
        try:
            self._socket.sendto(message, self.udp_address)
        except OSError:  # nobody listening, or the network is down: the packet is lost
            self.send_errors += 1

    def _run(self):
        sampled = any(cell.replay is None for cell in self.cells)
        next_sample = 0.0 if sampled else float("inf")
        while not self._stop.is_set():
            now = self.clock() - self._t0
            next_t = min(next_sample, min(cell.next_replay_s() for cell in self.cells))
            if now < next_t:
                wait = min(next_t - now, 0.1)  # after the last sample: idle, stoppable
                if self.pty is not None:
                    self.pty.read(wait)  # the host sends nothing the cells use
                    self.pty.flush()
                else:
                    self._stop.wait(wait)
                continue
            for message in self.tick(next_t, sample=next_t >= next_sample):
                self._send(message)
            if next_t >= next_sample:
                next_sample += self.period_s
                if now - next_sample > 0.1:
                    next_sample = now  # fell behind (a stalled machine): no burst


def _stamp(t):
    """A packet's device timestamp: microseconds, wrapping at 32 bits."""
    return int(round(t * 1e6)) & 0xFFFFFFFF
