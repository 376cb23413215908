"""Receiver-side meaning of intact frames: sessions, sequence gaps, clocks and spikes.

A session starts with a HELLO whose session id differs from the current one (a boot or a
reset of the device); its sequence numbers start afresh and it brings the tick length,
window and neuron address map that SPIKES frames are read with. A SESSION frame (protocol
1.1) repeats a HELLO's parameters and names its layout by a CRC: with the layout of a HELLO
received earlier it counts as that HELLO, so a reset is followed from a short frame that a
noisy line lets through far more often than the long HELLO. Frames carry the low 16 bits
of tick times; the decoder extends them to full tick counts by taking the value nearest to
the last known time (from HELLO, STATUS or the previous SPIKES frame), which is exact while
consecutive frames are less than 2**15 ticks apart (32 s at 1 ms ticks).

Ticks are reported as session-relative integers that keep counting past the device's 32-bit
wrap. Time never runs backwards within a session: a SPIKES or STATUS time before the last
SPIKES window means the device restarted and its HELLO was lost; SPIKES are then not read
until the new session's HELLO arrives. Nothing here raises on input: malformed payloads are
counted and skipped.
"""

from . import spikes as spike_codec
from .constants import (
    ACK,
    COMMAND,
    HEADER_SIZE,
    HELLO,
    RAW,
    SEQ_MODULO,
    SESSION,
    SPIKES,
    STATUS,
    TIME_MODULO,
    UNCHECKED_MAX,
)
from .messages import (
    hello_from_session,
    layout_crc,
    unpack_ack,
    unpack_command,
    unpack_hello,
    unpack_raw,
    unpack_session,
    unpack_status,
)
from .reader import FrameReader

_TICK_MODULO = 1 << 32


def unwrap(reference, value, modulo):
    """The integer congruent to value (mod modulo) nearest to reference."""
    d = (value - reference) % modulo
    if d >= modulo // 2:
        d -= modulo
    return reference + d


class SessionDecoder:
    """Interprets the frames a FrameReader delivers (pass decoder.frame as its handler).

    Calls the listener's methods, where it has them:
      on_hello(hello, new_session)     on_spikes(session_index, window_tick, neurons, ticks)
      (on_hello also for a SESSION frame of a known layout, with the Hello it stands for)
      on_raw(session_index, ticks, values)   on_status(status)   on_ack(ack)
    Counters: see counters().
    """

    def __init__(self, listener=None):
        self.listener = listener
        self.hello = None
        self.session_index = -1
        self.tick = 0
        self._expected_seq = -1
        self.sessions = 0
        self.sequence_gaps = 0
        self.frames_lost = 0
        self.malformed = 0
        self.unknown_types = 0
        self.spike_frames_without_session = 0
        self.spikes = 0
        self.by_type = [0, 0, 0, 0, 0, 0, 0]
        self._layout = None  # (layout CRC, Hello) of the last HELLO, whatever its session
        self._session_id = None  # the current session's id, when known (from HELLO or SESSION)
        self._last_window = None  # window start of the session's last SPIKES frame
        self._spikes_seq = None  # its seq, while no other frame with a time came after it
        self._unannounced = False  # the device restarted and its HELLO has not arrived yet
        # (seq, gap) of the frames since the last one whose time was checked (HELLO, or
        # SPIKES or STATUS read in a session): a restart may have begun among them.
        self._unchecked = []

    def counters(self):
        c = {
            "sessions": self.sessions,
            "sequence_gaps": self.sequence_gaps,
            "frames_lost": self.frames_lost,
            "malformed": self.malformed,
            "unknown_types": self.unknown_types,
            "spike_frames_without_session": self.spike_frames_without_session,
            "spikes": self.spikes,
        }
        for name, count in zip(
            ("hello", "spikes", "raw", "status", "command", "ack", "session"), self.by_type
        ):
            c[name + "_frames"] = count
        return c

    def _notify(self, method, *args):
        fn = getattr(self.listener, method, None)
        if fn is not None:
            fn(*args)

    def _track_seq(self, seq):
        gap = 0
        if self._expected_seq >= 0:
            gap = (seq - self._expected_seq) % SEQ_MODULO
            if gap:
                self.sequence_gaps += 1
                self.frames_lost += gap
        self._expected_seq = (seq + 1) % SEQ_MODULO
        return gap

    def _unchecked_frame(self, seq, gap):
        if len(self._unchecked) == UNCHECKED_MAX:
            self._unchecked.pop(0)
        self._unchecked.append((seq, gap))

    def _checked_frame(self, spikes_seq=None):
        """A frame whose time was checked; spikes_seq: its seq if it is a SPIKES frame."""
        if self._unchecked:
            self._unchecked = []
        self._spikes_seq = spikes_seq

    def _restarted(self, seq, gap, session_id=None):
        """Time went backwards, or a SESSION of an unknown layout named a new session: the
        device started a session whose HELLO was lost (SPEC 1.5). Charge its frames
        (_began_at_zero) and wait for its HELLO. session_id: the new session's, if known."""
        self._began_at_zero(seq, gap)
        self.hello = None
        self._unannounced = True
        self._session_id = session_id

    def _began_at_zero(self, seq, gap):
        """A session that began at seq 0 shows first in the frame with this seq, charged
        this gap against the session before. Its frames seen so far are this one and the
        unchecked ones just before it whose seqs rise to this one's: the gaps they were
        charged are withdrawn, and the seqs missing below this one are charged."""
        new = [(seq, gap)]
        for earlier, earlier_gap in reversed(self._unchecked):
            if earlier >= new[-1][0]:
                break
            new.append((earlier, earlier_gap))
        expected = 0
        for frame_seq, frame_gap in reversed(new):
            if frame_gap:
                self.sequence_gaps -= 1
                self.frames_lost -= frame_gap
            if frame_seq != expected:
                self.sequence_gaps += 1
                self.frames_lost += frame_seq - expected
            expected = frame_seq + 1
        self._unchecked = []

    def frame(self, frame_type, seq, body, n):
        start = HEADER_SIZE
        end = start + n
        if frame_type == HELLO:
            self._hello(seq, body, start, end)
            return
        if frame_type == SESSION:
            self._session(seq, body, start, end)
            return
        gap = self._track_seq(seq)
        if frame_type > SESSION:
            self.unknown_types += 1
            self._unchecked_frame(seq, gap)
            return
        try:
            if frame_type == SPIKES:
                self._spikes(seq, gap, body, start, end)
                return
            if frame_type == STATUS:
                self._status(seq, gap, body, start, end)
                return
            if frame_type == RAW:
                self._raw(body, start, end)
            elif frame_type == ACK:
                ack = unpack_ack(body, start, end)
                self.by_type[ACK] += 1
                self._notify("on_ack", ack)
            elif frame_type == COMMAND:
                unpack_command(body, start, end)
                self.by_type[COMMAND] += 1
        except ValueError:
            self.malformed += 1
        self._unchecked_frame(seq, gap)

    def _parse(self, unpack, seq, body, start, end):
        """unpack(body, start, end), or None for a malformed payload (counted, tracked)."""
        try:
            return unpack(body, start, end)
        except ValueError:
            self.malformed += 1
            self._unchecked_frame(seq, self._track_seq(seq))
            return None

    def _hello(self, seq, body, start, end):
        hello = self._parse(unpack_hello, seq, body, start, end)
        if hello is None:
            return
        self.by_type[HELLO] += 1
        self._layout = (layout_crc(body, start, end), hello)
        self._announced(seq, hello)

    def _session(self, seq, body, start, end):
        session = self._parse(unpack_session, seq, body, start, end)
        if session is None:
            return
        self.by_type[SESSION] += 1
        held = self._layout
        if held is not None and held[0] == session.layout:
            if held[1].n_neurons == session.n_neurons:
                self._announced(seq, hello_from_session(held[1], session))
                return
        # A layout this receiver does not hold: its session's frames cannot be read until
        # its HELLO comes. Another id than the current session's shows a new session.
        gap = self._track_seq(seq)
        if self._session_id is not None and session.session != self._session_id:
            self._restarted(seq, gap, session.session)
            return
        if self.hello is None:
            self._unannounced = True
        self._session_id = session.session
        self._unchecked_frame(seq, gap)

    def _announced(self, seq, hello):
        """A HELLO, or a SESSION standing for one, parsed: start or follow its session."""
        new_session = self.hello is None or hello.session != self.hello.session
        if new_session:
            if self._unannounced and self._session_id in (None, hello.session):
                self._track_seq(seq)  # its seq numbers are being tracked already
            elif self._unannounced or self.sessions:  # after another session: it began at 0
                self._began_at_zero(seq, self._track_seq(seq))
            else:  # the receiver joined mid-stream: the frames before it are not lost
                self._expected_seq = (seq + 1) % SEQ_MODULO
            self._unannounced = False
            self.sessions += 1
            self.session_index += 1
            self.tick = hello.now_ticks
            self._last_window = None
        else:
            self._track_seq(seq)
            self.tick = unwrap(self.tick, hello.now_ticks, _TICK_MODULO)
        self._checked_frame()
        self.hello = hello
        self._session_id = hello.session
        self._notify("on_hello", hello, new_session)

    def _spikes(self, seq, gap, body, start, end):
        if self.hello is None:
            self.spike_frames_without_session += 1
            self._unchecked_frame(seq, gap)
            return
        neurons = []
        offsets = []
        try:
            t0 = spike_codec.decode(
                body, start, end, self.hello.n_neurons, self.hello.window_ticks, neurons, offsets
            )
        except ValueError:
            self.malformed += 1
            self._unchecked_frame(seq, gap)
            return
        base = unwrap(self.tick, t0, TIME_MODULO)
        if self._impossible_window(seq, base):
            self._restarted(seq, gap)
            self.spike_frames_without_session += 1
            return
        self._checked_frame(seq)
        self.tick = base
        self._last_window = base
        self.by_type[SPIKES] += 1
        self.spikes += len(neurons)
        self._notify("on_spikes", self.session_index, base, neurons, [base + o for o in offsets])

    def _impossible_window(self, seq, base):
        """True when a SPIKES window at `base` cannot belong to the current session (SPEC
        1.5): it starts before the last one, or, with only frames without a time between
        them, later than their number allows (one SPIKES frame at least per window): the
        device restarted and its new clock reads later in 16 bits."""
        if self._last_window is None:
            return False
        if base < self._last_window:
            return True
        if self._spikes_seq is None:
            return False
        frames = (seq - self._spikes_seq) % SEQ_MODULO
        return base - self._last_window > frames * self.hello.window_ticks

    def _status(self, seq, gap, body, start, end):
        try:
            status = unpack_status(body, start, end)
        except ValueError:
            self.malformed += 1
            self._unchecked_frame(seq, gap)
            return
        if self.hello is None:
            self._unchecked_frame(seq, gap)
        else:
            now = unwrap(self.tick, status.now_ticks, _TICK_MODULO)
            if self._last_window is not None and now < self._last_window:
                self._restarted(seq, gap)
            else:
                self._checked_frame()
                self.tick = now
        self.by_type[STATUS] += 1
        self._notify("on_status", status)

    def _raw(self, body, start, end):
        t0, dts, values = unpack_raw(body, start, end)
        self.by_type[RAW] += 1
        if self.hello is not None:
            base = unwrap(self.tick, t0, TIME_MODULO)
            self._notify("on_raw", self.session_index, [base + dt for dt in dts], values)


class _Collector:
    def __init__(self):
        self.session = []
        self.neuron = []
        self.tick = []
        self.hellos = []

    def on_hello(self, hello, new_session):
        if new_session:
            self.hellos.append(hello)

    def on_spikes(self, session_index, window_tick, neurons, ticks):
        self.session.extend([session_index] * len(neurons))
        self.neuron.extend(neurons)
        self.tick.extend(ticks)


def decode_log(data, chunk=4096):
    """Decode a captured byte log with the portable decoder, fed in chunks as a serial
    port would deliver it. Returns (counters, sessions, neurons, ticks, hellos): the
    framing and session counters merged in one dict, three parallel lists with one entry
    per spike, and the HELLO of each session."""
    collector = _Collector()
    decoder = SessionDecoder(collector)
    reader = FrameReader(decoder.frame)
    for i in range(0, len(data), chunk):
        reader.feed(data[i : i + chunk])
    counters = reader.counters()
    counters.update(decoder.counters())
    return counters, collector.session, collector.neuron, collector.tick, collector.hellos
