"""The palm's robot-skin cells (TUM CellulARSkin family), through a host adapter.

The cells' own wire format is not public (docs/references.md [skin]), so the host reads a
documented adapter format, defined here and replaceable: one packet per cell update. The
cells are event-driven (send-on-delta): a cell sends when one of its values changed by more
than a threshold, and at least every so many ms, so packets of different cells arrive in
any order and at varying rates.

Adapter packet, 28 bytes, every multi-byte field little-endian; a cell's 3 forces, 3
accelerations and 2 temperatures are the layout's SKIN_FORCES, SKIN_ACCELERATIONS and
SKIN_TEMPERATURES (the struct follows them, this table is for 3, 3, 2):

    offset  size  type      field
    0       2     u8[2]     magic A5 5A
    2       1     u8        version, 1
    3       1     u8        sequence number, per cell, +1 per packet that cell sends (wraps)
    4       2     u16       cell id: bits 13..0 the id 0..16382 (16383 is the cells'
                            broadcast address, invalid as a source); bits 15..14 zero
    6       4     u32       device timestamp, microseconds (wraps every 71.6 min)
    10      6     u16[3]    normal force, raw counts (0 = no force)
    16      6     int16[3]  acceleration x y z, 1/1024 g per count (+-32 g)
    22      4     int16[2]  temperature, 0.01 C per count
    26      2     u16       CRC-16/CCITT-FALSE (shared_protocol.crc16) of bytes 0..25

Transports: a byte stream (serial; the packets back to back, found by their magic), or UDP,
one packet per datagram. Both decode with the same functions. At 7 cells x 250 Hz the
stream's worst case is 49,000 bytes/s, which 1,000,000 baud carries with room to spare.

Units: force [N] = counts / counts_per_n, configurable per cell and axis (the adapter's
default 1000 counts/N is 1 mN per count; real cells need their calibration); acceleration
[g] = counts / 1024; temperature [C] = counts * 0.01.

Which cells exist, and their order, come from neurohand.layout (Layout.skin_cell_ids): a
packet from any other cell is counted (unknown_cell) and skipped.
"""

import socket
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np

from shared_protocol.crc16 import crc16

from ..layout import SKIN_ACCELERATIONS, SKIN_CELL_IDS, SKIN_FORCES, SKIN_TEMPERATURES, Layout
from ..link.serial_link import ReaderThread, StreamProtocol, open_serial, reason
from . import SensorError, SensorReader, scale_array
from .scanner import Counted, SyncScanner

__all__ = [
    "SensorError",
    "SkinReader",
    "SkinSample",
    "SkinPacket",
    "SkinStreamParser",
    "SkinDatagramParser",
    "encode_packet",
    "packet_problem",
    "unpack_packet",
    "to_physical",
]

MAGIC = b"\xa5\x5a"
VERSION = 1
# magic, version, seq, cell id, timestamp, forces, accelerations, temperatures, CRC
PACKET = struct.Struct("<2sBBHI%dH%dh%dhH" % (SKIN_FORCES, SKIN_ACCELERATIONS, SKIN_TEMPERATURES))
PACKET_SIZE = PACKET.size  # 28
CRC_END = PACKET_SIZE - 2
BROADCAST_ID = 16383
MAX_CELL_ID = BROADCAST_ID - 1

ACCEL_G_PER_COUNT = 1.0 / 1024.0
TEMP_C_PER_COUNT = 0.01
DEFAULT_FORCE_COUNTS_PER_N = 1000.0
DEFAULT_BAUD = 1_000_000


@dataclass(frozen=True)
class SkinPacket:
    """One cell update, in raw counts."""

    cell_id: int
    seq: int
    timestamp_us: int
    force: tuple  # 3 x u16
    accel: tuple  # 3 x int16
    temp: tuple  # 2 x int16


def encode_packet(p, version=VERSION):
    """The 28 bytes of a packet (the adapter's side: the emulator and the tests)."""
    body = PACKET.pack(
        MAGIC, version, p.seq & 0xFF, p.cell_id, p.timestamp_us & 0xFFFFFFFF,
        *p.force, *p.accel, *p.temp, 0,
    )  # fmt: skip
    return body[:CRC_END] + struct.pack("<H", crc16(body, 0, CRC_END))


def packet_problem(buf, pos=0):
    """What is wrong with the 28 bytes at buf[pos:]: "bad_header", "crc_errors" or None."""
    if buf[pos : pos + 2] != MAGIC or buf[pos + 2] != VERSION:
        return "bad_header"
    if crc16(buf, pos, pos + CRC_END) != struct.unpack_from("<H", buf, pos + CRC_END)[0]:
        return "crc_errors"
    return None


def unpack_packet(buf, pos=0):
    """The SkinPacket of 28 checked bytes at buf[pos:]."""
    _, _, seq, cell_id, stamp, *values, _ = PACKET.unpack_from(buf, pos)
    a, t = SKIN_FORCES, SKIN_FORCES + SKIN_ACCELERATIONS
    return SkinPacket(cell_id, seq, stamp, tuple(values[:a]), tuple(values[a:t]), tuple(values[t:]))


class _SkinParser(Counted):
    """What both transports share: the known cells, sequence tracking, the counters.

    Counters: packets_ok, crc_errors, bad_header (wrong magic in a datagram, or a version
    other than 1), truncated (a packet cut short: a short datagram, or in a stream a packet
    whose CRC fails with a magic, the next packet's start, inside it), oversized (a
    datagram longer than a packet), unknown_cell (a cell id not in the layout, or out of
    range), bytes_discarded (bytes not part of an accepted packet, unknown cells'
    included), seq_gaps (a cell's sequence number jumped: its packets were lost).
    """

    COUNTERS = (
        "packets_ok",
        "crc_errors",
        "bad_header",
        "truncated",
        "oversized",
        "unknown_cell",
        "bytes_discarded",
        "seq_gaps",
    )

    def __init__(self, cell_ids=SKIN_CELL_IDS):
        super().__init__()
        self.cell_ids = frozenset(cell_ids)
        self._last_seq = {}

    def _accept(self, packet):
        """Count a well-formed packet; True if it comes from a cell of the layout."""
        if packet.cell_id not in self.cell_ids:
            self.unknown_cell += 1
            self.bytes_discarded += PACKET_SIZE
            return False
        last = self._last_seq.get(packet.cell_id)
        if last is not None and packet.seq != (last + 1) & 0xFF:
            self.seq_gaps += 1
        self._last_seq[packet.cell_id] = packet.seq
        self.packets_ok += 1
        return True


class SkinStreamParser(SyncScanner, _SkinParser):
    """Packets back to back in a byte stream: `feed(chunk)` returns the SkinPackets the
    chunk completes, whatever its size and split points. A packet starts at the magic; a
    bad version or CRC costs one byte and the search goes on from the next magic
    (scanner.py), so a packet starting inside a damaged one is still found. Never raises;
    holds at most one packet's worth of bytes between calls."""

    SYNC = MAGIC

    def _examine(self, buf, pos):
        if len(buf) - pos < 3:
            return None  # the version is still arriving
        if buf[pos + 2] != VERSION:
            return 0, "bad_header"
        if len(buf) - pos < PACKET_SIZE:
            return None  # the packet is still arriving
        if packet_problem(buf, pos) is not None:
            # Cut short by the next packet? Then its magic lies inside, or starts in the
            # last byte: wait for the byte after it, so that any split counts alike.
            end = pos + PACKET_SIZE
            if len(buf) == end and buf[end - 1] == MAGIC[0]:
                return None
            cut = buf.find(MAGIC, pos + 1, end + 1) >= 0
            return 0, "truncated" if cut else "crc_errors"
        packet = unpack_packet(buf, pos)
        return PACKET_SIZE, packet if self._accept(packet) else None


class SkinDatagramParser(_SkinParser):
    """One packet per UDP datagram: `feed(datagram)` returns its SkinPacket, or None."""

    def feed(self, datagram):
        n = len(datagram)
        header = MAGIC + bytes((VERSION,))
        if datagram[:3] != header[:n]:
            problem = "bad_header"
        elif n < PACKET_SIZE:
            problem = "truncated"
        elif n > PACKET_SIZE:
            problem = "oversized"
        else:
            problem = packet_problem(datagram)
        if problem is not None:
            self._count(problem)
            self.bytes_discarded += n
            return None
        packet = unpack_packet(datagram)
        return packet if self._accept(packet) else None


# --- units ---------------------------------------------------------------------------------


def to_physical(packet, counts_per_n=DEFAULT_FORCE_COUNTS_PER_N):
    """(forces N (3,), acceleration g (3,), temperatures C (2,)) of a packet; counts_per_n is
    that cell's: a number or one per axis."""
    forces = np.asarray(packet.force, dtype=float) / counts_per_n
    accel = np.asarray(packet.accel, dtype=float) * ACCEL_G_PER_COUNT
    temps = np.asarray(packet.temp, dtype=float) * TEMP_C_PER_COUNT
    return forces, accel, temps


# --- the reader ----------------------------------------------------------------------------


@dataclass(frozen=True)
class SkinSample:
    host_time_s: float  # when its bytes arrived (the reader's clock, time.monotonic)
    cell_id: int
    forces: np.ndarray  # N, (3,)
    accel: np.ndarray  # g, (3,)
    temps: np.ndarray  # C, (2,)
    cell_index: int  # position of the cell in Layout.skin_cell_ids
    device_time_us: int  # the cell's timestamp (u32, wraps)
    seq: int


class SkinReader(SensorReader):
    """The skin adapter on a serial port (`port`) or a UDP socket (`udp_bind`, a (host,
    port) address; port 0 picks a free one, see `udp_address`): delivers SkinSample
    objects to `on_sample(sample)` in the reader thread if given, else to `samples()`.

    A port that cannot be opened or bound raises SensorError. A read error (the adapter
    unplugged, the socket closed) sets `lost` and counts in read_errors; the reader stops,
    nothing is raised. Reopen with a new SkinReader.
    """

    def __init__(
        self,
        port=None,
        udp_bind=None,
        baud=DEFAULT_BAUD,
        layout=None,
        force_counts_per_n=DEFAULT_FORCE_COUNTS_PER_N,
        on_sample=None,
        queue_size=4096,
        clock=time.monotonic,
    ):
        if (port is None) == (udp_bind is None):
            raise ValueError("SkinReader needs either a serial port or a UDP bind address")
        layout = Layout() if layout is None else layout
        cells = layout.skin_cell_ids
        bad = [c for c in cells if not (isinstance(c, int) and 0 <= c <= MAX_CELL_ID)]
        if bad:
            raise ValueError("skin cell ids must be 0..%d, not %r" % (MAX_CELL_ID, bad))
        self.port = port
        self.udp_bind = udp_bind
        self.baud = baud
        self.cell_ids = cells
        self.cell_index = {c: k for k, c in enumerate(cells)}
        self.force_counts_per_n = scale_array(
            force_counts_per_n, len(cells), SKIN_FORCES, "force_counts_per_n"
        )
        super().__init__(on_sample, queue_size, clock)
        self.parser = SkinStreamParser(cells) if port is not None else SkinDatagramParser(cells)
        self.udp_address = None
        self._socket = None

    # --- lifecycle -----------------------------------------------------------------------

    def start(self):
        """Open the serial port or bind the socket (SensorError if not), start reading."""
        if self.port is not None:
            link = open_serial(self.port, self.baud, "skin adapter")
            self._thread = ReaderThread(link, lambda: StreamProtocol(self._on_bytes, self._on_lost))
        else:
            self._socket = _bind_udp(self.udp_bind)
            self.udp_address = self._socket.getsockname()
            self._thread = threading.Thread(target=self._read_udp, name="skin-udp", daemon=True)
        self._thread.start()
        return self

    def _after_close(self):
        if self._socket is not None:
            self._socket.close()

    # --- from the adapter (reader thread) ------------------------------------------------

    def _on_bytes(self, data):
        arrival = self.clock()
        with self._lock:
            packets = self.parser.feed(data)
        for packet in packets:
            self.delivery.put(self.convert(packet, arrival))

    def _read_udp(self):
        sock = self._socket
        sock.settimeout(0.1)  # so that close() is seen
        while not self._closing:
            try:
                datagram = sock.recv(2048)
            except TimeoutError:
                continue
            except OSError:
                if not self._closing:
                    self.read_errors += 1
                    self._lost.set()
                return
            arrival = self.clock()
            with self._lock:
                packet = self.parser.feed(datagram)
            if packet is not None:
                self.delivery.put(self.convert(packet, arrival))

    def convert(self, packet, host_time_s):
        """The SkinSample of a packet from one of the layout's cells, in physical units."""
        k = self.cell_index[packet.cell_id]
        forces, accel, temps = to_physical(packet, self.force_counts_per_n[k])
        return SkinSample(
            host_time_s, packet.cell_id, forces, accel, temps, k, packet.timestamp_us, packet.seq
        )

    # --- to consumers: samples(), counters() (SensorReader) --------------------------------


def _bind_udp(address):
    try:
        host, port = address
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    except (TypeError, ValueError):
        raise SensorError(
            "skin UDP bind address must be (host, port), not %r" % (address,)
        ) from None
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # bursts of all cells
        sock.bind((host, port))
    except (OSError, OverflowError, TypeError) as exc:
        sock.close()
        raise SensorError(
            "cannot bind skin UDP socket to %s:%s: %s" % (host, port, reason(exc))
        ) from None
    return sock
