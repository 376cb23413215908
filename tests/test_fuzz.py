"""Damage fuzzing: random bytes, bit flips, truncation, insertion and deletion.

No exception escapes either decoder, the two decoders agree exactly, nothing that was not
sent is accepted, and the first intact frame after damage decodes. Hypothesis runs
derandomized so that CI sees the same cases every time.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neurohand.bench.protocol import encode_log, reference_workload, stretch_hello, windows_of
from neurohand.link.spikelog import read_log
from shared_protocol import cobs, frames
from shared_protocol import constants as C
from shared_protocol.crc16 import crc16
from shared_protocol.messages import Ack, Status, pack_ack, pack_status, session_of
from shared_protocol.reader import FrameReader
from shared_protocol.sender import FrameSender, SpikeWindow

FUZZ = settings(
    max_examples=200, deadline=None, derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)  # fmt: skip


def _clean_log():
    _, raster = reference_workload(seed=5, duration_s=1.0)
    log, _ = encode_log(windows_of(raster, 20), 10, 1000, 20, status_every_s=0.2)
    extra = bytearray(64)
    ack = frames.build(C.ACK, 0, bytes(extra[: pack_ack(Ack(3, C.CMD_PING, 0, 9, 99), extra, 0)]))
    status = Status([(0, 1)] * 5, now_ticks=1000, samples=1, spikes=2, frames=3)
    st_frame = frames.build(C.STATUS, 0, bytes(extra[: pack_status(status, extra, 0)]))
    return log + ack + st_frame + _sessions_after_resets(windows_of(raster, 20)[:8])


def _sessions_after_resets(windows):
    """Protocol 1.1: a reset whose HELLO is lost, followed from its SESSION frames alone,
    then one with another layout, whose SESSION the receiver cannot place until its HELLO."""
    log = bytearray()
    sender = FrameSender(lambda buf, n: log.extend(buf[:n]))
    spike_window = SpikeWindow(10, 20)
    second = stretch_hello(5, 1000, 20, session=2)
    third = stretch_hello(4, 1000, 20, session=3)
    for hello, neurons in ((second, 10), (third, 8)):
        sender.seq = 0
        sender.send_hello(hello)
        del log[len(log) - sender.wire.index(0) - 1 :]  # the HELLO is lost
        sender.send_session(session_of(hello))
        for index, spikes in enumerate(windows):
            spike_window.clear()
            for offset, neuron in spikes:
                if neuron < neurons:
                    spike_window.add(neuron, offset)
            spike_window.n_neurons = neurons
            sender.send_spikes(index * 20, spike_window)
            spike_window.n_neurons = 10
            if index == 2:
                sender.send_hello(hello)
                sender.send_session(session_of(hello))
    return bytes(log)


CLEAN = _clean_log()
CLEAN_SPIKES = read_log(CLEAN, "portable")
SENT = set(zip(CLEAN_SPIKES.neuron.tolist(), CLEAN_SPIKES.tick.tolist(), strict=True))
FRAME_ENDS = [i for i, b in enumerate(CLEAN) if b == 0]


def _decode_both(data):
    portable = read_log(data, "portable")
    fast = read_log(data, "fast")
    assert fast.counters == portable.counters
    assert np.array_equal(fast.session, portable.session)
    assert np.array_equal(fast.neuron, portable.neuron)
    assert np.array_equal(fast.tick, portable.tick)
    assert fast.hellos == portable.hellos
    return portable


@FUZZ
@given(st.binary(max_size=4000))
def test_random_bytes(data):
    _decode_both(data)


@pytest.mark.slow  # 200 mutated logs each: the full suite's
@FUZZ
@given(st.binary(max_size=2000), st.binary(max_size=300))
def test_random_bytes_around_a_clean_log(before, after):
    decoded = _decode_both(before + b"\x00" + CLEAN + after)
    assert decoded.counters["spikes"] == CLEAN_SPIKES.counters["spikes"]


def _accepted_spikes_were_sent(decoded):
    got = set(zip(decoded.neuron.tolist(), decoded.tick.tolist(), strict=True))
    assert got <= SENT


@pytest.mark.slow  # 200 mutated logs each: the full suite's
@FUZZ
@given(st.lists(st.integers(0, len(CLEAN) * 8 - 1), min_size=1, max_size=40))
def test_bit_flips(positions):
    data = bytearray(CLEAN)
    for bit in positions:
        data[bit // 8] ^= 1 << (bit % 8)
    _accepted_spikes_were_sent(_decode_both(bytes(data)))


@FUZZ
@given(st.integers(0, len(CLEAN)))
def test_truncation(cut):
    decoded = _decode_both(CLEAN[:cut])
    complete = sum(1 for end in FRAME_ENDS if end < cut)
    assert decoded.counters["frames_ok"] == complete
    assert decoded.counters["pending_bytes"] == cut - (
        FRAME_ENDS[complete - 1] + 1 if complete else 0
    )


@pytest.mark.slow  # 200 mutated logs each: the full suite's
@FUZZ
@given(
    st.lists(st.tuples(st.integers(0, len(CLEAN)), st.binary(min_size=1, max_size=8)), max_size=10)
)
def test_insertion(insertions):
    data = bytearray(CLEAN)
    for at, junk in sorted(insertions, reverse=True):
        data[at:at] = junk
    _accepted_spikes_were_sent(_decode_both(bytes(data)))


@pytest.mark.slow  # 200 mutated logs each: the full suite's
@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(CLEAN) - 1), st.integers(1, 8)), max_size=10))
def test_deletion(deletions):
    data = bytearray(CLEAN)
    for at, n in sorted(deletions, reverse=True):
        del data[at : at + n]
    _accepted_spikes_were_sent(_decode_both(bytes(data)))


@pytest.mark.slow
@FUZZ
@given(st.integers(1, len(FRAME_ENDS) - 1), st.data())
def test_damage_inside_one_frame_loses_only_that_frame(k, data):
    start, end = FRAME_ENDS[k - 1] + 1, FRAME_ENDS[k]  # frame k's bytes, delimiters untouched
    damaged = bytearray(CLEAN)
    flips = data.draw(st.lists(st.integers(start * 8, end * 8 - 1), min_size=1, max_size=6))
    for bit in flips:
        damaged[bit // 8] ^= 1 << (bit % 8)
    if damaged[start:end] == CLEAN[start:end]:
        return  # the flips cancelled out
    intact = CLEAN[:start] + CLEAN[end + 1 :]  # the same log without frame k
    decoded = _decode_both(bytes(damaged))
    without_k = read_log(intact, "portable")
    assert decoded.counters["frames_ok"] == without_k.counters["frames_ok"]
    assert decoded.neuron.tolist() == without_k.neuron.tolist()
    assert decoded.tick.tolist() == without_k.tick.tolist()
    assert decoded.counters["resyncs"] >= 1


def _frame_with_crc(body_without_crc, crc):
    body = bytes(body_without_crc) + bytes([crc & 0xFF, crc >> 8])
    out = bytearray(cobs.encoded_size_max(len(body)))
    return bytes(out[: cobs.encode_into(body, len(body), out)]) + b"\x00"


@pytest.mark.parametrize("delta", [1, 0x100, 0x8000, 0xFFFF])
def test_a_wrong_crc_is_never_accepted(delta):
    body = bytes([(C.PROTOCOL_VERSION << 4) | C.RAW, 0]) + bytes(4)
    good = crc16(body)
    got = []
    reader = FrameReader(lambda *frame: got.append(frame))
    reader.feed(_frame_with_crc(body, good ^ delta) + _frame_with_crc(body, good))
    assert reader.crc_errors == 1 and reader.frames_ok == 1 and len(got) == 1


def test_reader_memory_is_bounded():
    reader = FrameReader(lambda *frame: None)
    for _ in range(100):
        reader.feed(b"\x55" * 10_000)
    assert len(reader._run) == C.MAX_ENCODED and reader.counters()["pending_bytes"] == 0
    reader.feed(b"\x00" + CLEAN)
    assert reader.oversize_frames == 1 and reader.frames_ok == CLEAN.count(0)


def test_the_fast_decoder_is_reentrant():
    """Two threads decoding different logs at once (cffi releases the GIL during a call) get
    what each gets alone: the decoder keeps no state between or across calls."""
    import threading

    from neurohand.link.fastdecode import decode_log as fast

    rng = np.random.default_rng(9)
    clean = bytes(_clean_log())
    damaged = bytearray(clean)
    for at in rng.integers(0, len(damaged), 200):
        damaged[at] ^= 0x10
    logs = [clean * 20, bytes(damaged) * 20]
    alone = [fast(log) for log in logs]
    results = {}

    def decode(k):
        results[k] = [fast(logs[k % 2]) for _ in range(15)]

    threads = [threading.Thread(target=decode, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k, runs in results.items():
        want = alone[k % 2]
        for got in runs:
            assert got[0] == want[0]
            for a, b in zip(got[1:], want[1:]):
                np.testing.assert_array_equal(a, b)
