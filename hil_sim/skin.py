"""Emulated palm skin cells behind the host adapter: the adapter packets of
neurohand.sensors.skin (which documents every byte), sent on delta, over a pseudo-terminal or
as UDP datagrams to an address on this machine.

    skin = EmulatedSkin({1: cell_source, 2: ...}).start()            # over a pty: skin.port
    skin = EmulatedSkin(sources, transport="udp", udp_address=reader.udp_address).start()

Each cell's source(t) returns (forces N (3,), acceleration g (3,), temperatures C (2,)) at
device time t (s since start()). Every 1 / rate_hz s each cell samples its source and
quantises it to the packet's counts; it sends a packet only when one count changed by more
than its threshold since the cell's last packet, or when `heartbeat_ms` have passed since
then. `tick(t)` is that decision for one instant (the thread calls it; tests may too).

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


HEARTBEAT_SLACK_S = 1e-9  # the device clock is a float sum of periods: its rounding


class _Cell:
    def __init__(self, cell_id, source, counts_per_n, thresholds, heartbeat_s):
        self.cell_id = cell_id
        self.source = source
        self.counts_per_n = counts_per_n
        self.rule = SendOnDelta(
            thresholds_in_counts(thresholds, counts_per_n), heartbeat_s, HEARTBEAT_SLACK_S
        )
        self.seq = 0

    def counts(self, t):
        """The source at t as the packet's counts: forces, accelerations, temperatures."""
        forces, accel, temps = self.source(t)
        force = np.clip(np.rint(np.asarray(forces, float) * self.counts_per_n), 0, 0xFFFF)
        acc = np.clip(np.rint(np.asarray(accel, float) / ACCEL_G_PER_COUNT), -32768, 32767)
        temp = np.clip(np.rint(np.asarray(temps, float) / TEMP_C_PER_COUNT), -32768, 32767)
        return np.concatenate([force, acc, temp]).astype(np.int64)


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
        heartbeat_ms=100.0,
        bad_cell_id=BROADCAST_ID,
        seed=0,
        history=100_000,
        clock=time.monotonic,
    ):
        if transport not in TRANSPORTS:
            raise ValueError("transport must be one of %s, not %r" % (TRANSPORTS, transport))
        if transport == "udp" and udp_address is None:
            raise ValueError("a UDP skin needs udp_address, the (host, port) it sends to")
        if not sources or not all(callable(s) for s in sources.values()):
            raise ValueError("sources must map each cell id to a callable source(t)")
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

    def tick(self, t):
        """The messages (bytes) sent at device time t, faults applied: first a stray packet
        for each pending "bad_cell", then one packet per cell that is due."""
        stamp = int(round(t * 1e6)) & 0xFFFFFFFF
        with self._lock:
            strays = self._faults.count("bad_cell")
            self._faults = collections.deque(f for f in self._faults if f != "bad_cell")
        stray = SkinPacket(self.bad_cell_id, 0, stamp, (0, 0, 0), (0, 0, 0), (0, 0))
        out = [self._message(stray, t, "bad_cell") for _ in range(strays)]
        f, a = SKIN_FORCES, SKIN_FORCES + SKIN_ACCELERATIONS
        for cell in self.cells:
            counts = cell.counts(t)
            if not cell.rule.due(t, counts):
                continue
            packet = SkinPacket(
                cell.cell_id, cell.seq, stamp, tuple(counts[:f].tolist()),
                tuple(counts[f:a].tolist()), tuple(counts[a:].tolist()),
            )  # fmt: skip
            cell.seq = (cell.seq + 1) & 0xFF
            cell.rule.sent(t, counts)
            with self._lock:
                fault = self._faults.popleft() if self._faults else None
            out.append(self._message(packet, t, fault))
        return out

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
        next_t = 0.0
        while not self._stop.is_set():
            now = self.clock() - self._t0
            if now < next_t:
                if self.pty is not None:
                    self.pty.read(next_t - now)  # the host sends nothing the cells use
                    self.pty.flush()
                else:
                    self._stop.wait(next_t - now)
                continue
            for message in self.tick(next_t):
                self._send(message)
            next_t += self.period_s
            if now - next_t > 0.1:
                next_t = now  # fell behind (a stalled machine): no burst
