"""The fingertip DAQ and palm skin drivers: parsers on exact bytes, arbitrary chunking and
damage; then each driver against its byte-exact emulator over a real pty (and UDP)."""

import binascii
import socket
import struct
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil_sim.optoforce import EmulatedOptoForce
from hil_sim.skin import EmulatedSkin, Replay, Thresholds
from neurohand.layout import FINGERTIPS, SKIN_CELL_IDS, Layout
from neurohand.sensors import SensorError
from neurohand.sensors import optoforce as of
from neurohand.sensors import skin as sk

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _wait(predicate, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def _feed_all(parser, data, cuts=()):
    """Feed `data` split at `cuts`; everything the parser returned."""
    out, last = [], 0
    for cut in sorted(set(cuts)) + [len(data)]:
        out += parser.feed(data[last:cut])
        last = cut
    return out


def _frame_key(item):
    if isinstance(item, of.ConfigReply):
        return ("reply", item.error)
    return (item.format.header, item.counter, item.status, item.counts.tolist())


# --- OptoForce: exact bytes ----------------------------------------------------------------


def test_config_command_is_the_reference_example():
    # the drivers' example ([optoforce]): 100 Hz, 15 Hz filter, no zero -> 170 0 50 3 10 4 0 0 237
    command = of.build_config(of.SPEED_100_HZ, of.FILTER_15_HZ, of.ZERO_UNTARE)
    assert list(command) == [170, 0, 50, 3, 10, 4, 0, 0, 237]
    assert of.parse_config(command) == of.Config(10, 4, 0)
    for speed, filt, zero in [(3, 0, 255), (1, 6, 0), (100, 2, 255), (0, 0, 0)]:
        command = of.build_config(speed, filt, zero)
        assert struct.unpack(">H", command[7:])[0] == 223 + speed + filt + zero
        assert of.parse_config(command) == of.Config(speed, filt, zero)
    assert of.parse_config(command[:-1] + b"\x00") is None  # bad checksum


@pytest.mark.parametrize("args", [(256, 0, 0), (-1, 0, 0), (3, 7, 0), (3, 0, 1), (3.0, 0, 0)])
def test_config_command_rejects_codes_the_daq_does_not_have(args):
    with pytest.raises(ValueError, match="OptoForce"):
        of.build_config(*args)


def test_hand_computed_frame_decodes():
    # 1 sensor 3 axes, counter 0x0102, status 0, Fx 100, Fy -2, Fz 1000.
    # checksum = 0xAA+0x07+0x08+0x0A + 0x01+0x02 + 0 + 0x64 + 0xFF+0xFE + 0x03+0xE8 = 1042
    frame = bytes.fromhex("AA 07 08 0A 01 02 00 00 00 64 FF FE 03 E8 04 12")
    assert of.build_frame(of.FORMAT_1X3, 0x0102, 0, [100, -2, 1000]) == frame
    parser = of.OptoForceParser()
    (decoded,) = parser.feed(frame)
    assert decoded.format == of.FORMAT_1X3 and decoded.counter == 0x0102
    assert decoded.status == 0 and decoded.counts.tolist() == [[100, -2, 1000]]
    assert parser.counters() == dict.fromkeys(of.OptoForceParser.COUNTERS, 0) | {"frames_ok": 1}


def test_every_frame_format_and_the_config_reply():
    four = np.arange(-6, 6).reshape(4, 3) * 1000
    six = [[1, -1, 2, -2, 3, -3]]
    stream = (
        of.build_frame(of.FORMAT_4X3, 7, 0, four)
        + of.build_frame(of.FORMAT_1X6, 8, 0x0200, six)
        + bytes.fromhex("AA 00 50 01 00 00 FB")  # reply, err 0: 0xAA+0x50+0x01 = 0xFB
        + of.build_reply(3)
    )
    assert [len(of.build_frame(f, 0, 0, np.zeros(f.n_sensors * f.n_axes))) for f in (
        of.FORMAT_1X3, of.FORMAT_4X3, of.FORMAT_1X6)] == [16, 34, 22]  # fmt: skip
    parser = of.OptoForceParser()
    a, b, c, d = parser.feed(stream)
    assert a.counts.shape == (4, 3) and a.counts.tolist() == four.tolist()
    assert b.counts.tolist() == six and b.status == 0x0200
    assert c == of.ConfigReply(0) and c.ok and d == of.ConfigReply(3) and not d.ok
    assert parser.replies == 2 and parser.reply_errors == 1 and parser.frames_ok == 2


def test_status_word():
    # DAQ: communication (010), sensor: temperature (100), overload Fx and Tz, several, #5
    word = 0b010_100_100001_1_101
    status = of.decode_status(word)
    assert (status.daq_error, status.sensor_error) == (2, 4)
    assert status.overload == ("Fx", "Tz")
    assert status.several_sensors and status.faulty_sensor == 5 and not status.ok
    assert of.encode_status(2, 4, ("Fx", "Tz"), True, 5) == word
    assert of.decode_status(0).ok and of.decode_status(0).overload == ()
    assert of.decode_status(1 << 7).overload == ("Fz",)
    assert of.decode_status(1 << 13).daq_error == 1  # DAQ error
    assert of.decode_status(1 << 10).sensor_error == 1  # sensor not detected


def test_counts_to_newton():
    assert of.counts_to_newton([[16037, 0, -16037]], of.DEFAULT_SENSITIVITY).tolist() == [
        [40.0, 0.0, -40.0]
    ]
    per_axis = of.counts_to_newton(np.full((4, 3), 600), [100, 200, 300])
    assert per_axis.tolist() == [[6.0, 3.0, 2.0]] * 4
    per_sensor = np.arange(1, 13).reshape(4, 3)
    assert np.allclose(of.counts_to_newton(per_sensor * 10, per_sensor), 10.0)
    for bad in ([1, 2], -400.0, 0.0, np.ones((2, 3))):
        with pytest.raises(ValueError, match="sensitivity"):
            of.counts_to_newton(np.zeros((4, 3)), bad)


def test_daq_converts_frames_to_newtons():
    daq = of.OptoForceDAQ("/dev/unused", sensors=("thumb",), sensitivity=[100, 200, 400],
                          torque_sensitivity=1000)  # fmt: skip
    (frame,) = of.OptoForceParser().feed(
        of.build_frame(of.FORMAT_1X6, 5, 1 << 7, [100, -200, 4000, 500, -1000, 0])
    )
    sample = daq.convert(frame, 12.5)
    assert (sample.host_time_s, sample.counter, sample.status.overload) == (12.5, 5, ("Fz",))
    assert sample.forces.tolist() == [[1.0, -1.0, 10.0]]
    assert sample.torques.tolist() == [[0.5, -1.0, 0.0]]
    (frame,) = of.OptoForceParser().feed(of.build_frame(of.FORMAT_4X3, 0, 0, np.zeros(12)))
    assert daq.convert(frame, 0.0) is None and daq.counters()["format_mismatch"] == 1
    with pytest.raises(ValueError, match="int16"):
        of.build_frame(of.FORMAT_1X3, 0, 0, [40000, 0, 0])


def test_counter_gaps_wrap_at_16_bits():
    parser = of.OptoForceParser()
    stream = b"".join(
        of.build_frame(of.FORMAT_1X3, c, 0, [c % 7, 0, 0]) for c in (65534, 65535, 0, 1)
    )
    assert len(parser.feed(stream)) == 4 and parser.counter_gaps == 0
    parser.feed(of.build_frame(of.FORMAT_1X3, 3, 0, [0, 0, 0]))
    assert parser.counter_gaps == 1


def test_bad_checksum_and_unknown_header_resynchronise():
    good = [of.build_frame(of.FORMAT_1X3, c, 0, [c, -c, 2 * c]) for c in range(3)]
    bad = bytearray(good[1])
    bad[9] ^= 0x01  # a flipped data bit
    stream = good[0] + b"\xaa\x07\x09\x0a junk" + bytes(bad) + good[2]
    parser = of.OptoForceParser()
    frames = parser.feed(stream)
    assert [f.counter for f in frames] == [0, 2]
    assert parser.checksum_errors == 1 and parser.bad_headers == 1 and parser.counter_gaps == 1
    assert parser.bytes_discarded == len(b"\xaa\x07\x09\x0a junk") + len(bad)


# --- OptoForce: any chunking, any damage -----------------------------------------------------

_formats = st.sampled_from([of.FORMAT_1X3, of.FORMAT_4X3, of.FORMAT_1X6])


@st.composite
def _daq_stream(draw):
    """A stream of frames and replies, with junk (0xAA and header prefixes included)."""
    parts = []
    for counter in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(["frame", "frame", "reply", "junk"]))
        if kind == "frame":
            fmt = draw(_formats)
            n = fmt.n_sensors * fmt.n_axes
            counts = draw(st.lists(st.integers(-32768, 32767), min_size=n, max_size=n))
            parts.append(of.build_frame(fmt, counter, draw(st.integers(0, 0xFFFF)), counts))
        elif kind == "reply":
            parts.append(of.build_reply(draw(st.integers(0, 255))))
        else:
            junk = draw(st.sampled_from([b"\xaa", b"\xaa\x07", b"\xaa\x07\x08", b"\xaa\x00"]))
            parts.append(junk + draw(st.binary(max_size=20)))
    return b"".join(parts)


@FUZZ
@given(_daq_stream(), st.lists(st.integers(0, 400), max_size=12))
def test_daq_parser_any_split_gives_the_same_frames(stream, cuts):
    whole, split = of.OptoForceParser(), of.OptoForceParser()
    expected = [_frame_key(x) for x in whole.feed(stream)]
    assert [
        _frame_key(x) for x in _feed_all(split, stream, [c for c in cuts if c < len(stream)])
    ] == (expected)
    assert split.counters() == whole.counters()


def _assert_all_valid(items):
    for item in items:
        if isinstance(item, of.RawFrame):
            assert item.raw[:4] in of.FORMATS and len(item.raw) == item.format.length
            assert of.checksum(item.raw[:-2]) == int.from_bytes(item.raw[-2:], "big")


@FUZZ
@given(st.binary(max_size=600), st.lists(st.integers(0, 700), max_size=8))
def test_daq_parser_random_bytes_never_raise(data, cuts):
    parser = of.OptoForceParser()
    _assert_all_valid(_feed_all(parser, data, [c for c in cuts if c < len(data)]))
    tail = [of.build_frame(of.FORMAT_4X3, 900 + k, 0, np.full(12, k)) for k in range(4)]
    items = parser.feed(b"".join(tail))
    _assert_all_valid(items)
    assert _frame_key(items[-1]) == _frame_key(of.OptoForceParser().feed(tail[-1])[0])
    assert len(parser._buf) < 34  # bounded: at most one frame waits


@FUZZ
@given(
    _daq_stream(),
    st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 7)), max_size=6),
    st.integers(0, 10**6),
    st.binary(max_size=30),
)
def test_daq_parser_damaged_streams(stream, flips, cut_at, inserted):
    data = bytearray(stream)
    for position, bit in flips:
        if data:
            data[position % len(data)] ^= 1 << bit
    cut = cut_at % (len(data) + 1)
    data = data[:cut] + inserted + data[cut + len(inserted) // 2 :]  # lose and add bytes
    parser = of.OptoForceParser()
    items = parser.feed(bytes(data))
    _assert_all_valid(items)
    tail = [of.build_frame(of.FORMAT_1X3, k, 0, [k, k, k]) for k in range(4)]
    items = parser.feed(b"".join(tail))
    _assert_all_valid(items)
    assert items and _frame_key(items[-1]) == (of.FORMAT_1X3.header, 3, 0, [[3, 3, 3]])


# --- skin: exact bytes ---------------------------------------------------------------------


def _skin_packet(cell=3, seq=9, stamp=123456, force=(100, 2000, 65535), accel=(-1024, 0, 1024)):
    return sk.SkinPacket(cell, seq, stamp, force, accel, (2500, -1000))


def test_skin_packet_bytes():
    data = sk.encode_packet(_skin_packet())
    body = (
        b"\xa5\x5a\x01\x09"  # magic, version 1, seq 9
        + b"\x03\x00"  # cell 3
        + (123456).to_bytes(4, "little")
        + b"\x64\x00\xd0\x07\xff\xff"  # forces 100, 2000, 65535
        + b"\x00\xfc\x00\x00\x00\x04"  # acceleration -1024, 0, 1024
        + b"\xc4\x09\x18\xfc"  # temperatures 2500, -1000
    )
    assert len(data) == sk.PACKET_SIZE == 28
    assert data == body + binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
    assert sk.packet_problem(data) is None and sk.unpack_packet(data) == _skin_packet()
    forces, accel, temps = sk.to_physical(sk.unpack_packet(data), 1000.0)
    assert forces.tolist() == [0.1, 2.0, 65.535]
    assert accel.tolist() == [-1.0, 0.0, 1.0]
    assert temps.tolist() == pytest.approx([25.0, -10.0])
    assert sk.to_physical(sk.unpack_packet(data), [100, 1000, 65535])[0].tolist() == [1, 2, 1]


def test_skin_datagrams_each_problem_counted():
    parser = sk.SkinDatagramParser(SKIN_CELL_IDS)
    good = sk.encode_packet(_skin_packet())
    assert parser.feed(good) == _skin_packet()
    wrong_version = bytearray(good)
    wrong_version[2] = 2
    bad_crc = bytearray(good)
    bad_crc[12] ^= 0x10
    cases = {
        "truncated": [good[:27], good[:1], b""],
        "oversized": [good + b"\x00"],
        "bad_header": [b"\x5a\xa5" + good[2:], bytes(wrong_version), b"xy"],
        "crc_errors": [bytes(bad_crc)],
        "unknown_cell": [
            sk.encode_packet(_skin_packet(cell=8)),  # not one of the palm's
            sk.encode_packet(_skin_packet(cell=sk.BROADCAST_ID)),
            sk.encode_packet(_skin_packet(cell=3 | 0x4000)),  # bits 15..14 set
        ],
    }
    discarded = 0
    for problem, datagrams in cases.items():
        for datagram in datagrams:
            assert parser.feed(datagram) is None
            discarded += len(datagram)
        assert getattr(parser, problem) == len(datagrams), problem
    assert parser.packets_ok == 1 and parser.bytes_discarded == discarded
    assert parser.feed(sk.encode_packet(_skin_packet(seq=10))) is not None
    assert parser.feed(sk.encode_packet(_skin_packet(seq=13))) is not None
    assert parser.seq_gaps == 1


def test_skin_stream_resynchronises_and_counts():
    packets = [_skin_packet(cell=c, seq=0) for c in (1, 2, 3, 4)]
    data = [sk.encode_packet(p) for p in packets]
    bad_crc = bytearray(data[1])
    bad_crc[-1] ^= 0xFF
    stream = (
        b"noise"
        + data[0][:17]  # truncated: the next packet starts inside it
        + data[0]
        + bytes(bad_crc)
        + sk.encode_packet(_skin_packet(cell=99))  # not in the layout
        + data[2][:2]
        + b"\x07"  # magic, wrong version
        + data[3]
    )
    parser = sk.SkinStreamParser(SKIN_CELL_IDS)
    out = parser.feed(stream)
    assert out == [packets[0], packets[3]]
    assert parser.counters() == {
        "packets_ok": 2,
        "crc_errors": 1,
        "bad_header": 1,
        "truncated": 1,
        "oversized": 0,
        "unknown_cell": 1,
        "bytes_discarded": len(stream) - 2 * 28,
        "seq_gaps": 0,
    }


def test_skin_cells_come_from_the_layout():
    layout = Layout(skin_cell_ids=(40, 12))
    reader = sk.SkinReader(
        udp_bind=("127.0.0.1", 0), layout=layout, force_counts_per_n=[[1] * 3, [2] * 3]
    )
    assert reader.cell_ids == (40, 12) and reader.cell_index == {40: 0, 12: 1}
    assert reader.force_counts_per_n.shape == (2, 3)
    parser = reader.parser
    assert parser.feed(sk.encode_packet(_skin_packet(cell=12))) is not None
    assert parser.feed(sk.encode_packet(_skin_packet(cell=1))) is None
    sample = reader.convert(_skin_packet(cell=12, force=(2, 4, 6)), 0.0)
    assert sample.cell_index == 1 and sample.forces.tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(ValueError, match="force_counts_per_n"):
        sk.SkinReader(udp_bind=("127.0.0.1", 0), force_counts_per_n=[1, 2])
    with pytest.raises(ValueError, match="0..16382"):
        sk.SkinReader(udp_bind=("127.0.0.1", 0), layout=Layout(skin_cell_ids=(1, 16383)))
    with pytest.raises(ValueError, match="either"):
        sk.SkinReader()
    with pytest.raises(ValueError, match="either"):
        sk.SkinReader(port="/dev/null", udp_bind=("127.0.0.1", 0))


@st.composite
def _skin_stream(draw):
    parts = []
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(["packet", "packet", "junk", "cut"]))
        packet = sk.encode_packet(
            _skin_packet(
                cell=draw(st.sampled_from([1, 2, 7, 8])),
                seq=draw(st.integers(0, 255)),
                force=tuple(draw(st.lists(st.integers(0, 65535), min_size=3, max_size=3))),
            )
        )
        if kind == "packet":
            parts.append(packet)
        elif kind == "cut":
            parts.append(packet[: draw(st.integers(1, 27))])
        else:
            parts.append(draw(st.sampled_from([b"\xa5", b"\xa5\x5a", b""])) + draw(st.binary()))
    return b"".join(parts)


@FUZZ
@given(_skin_stream(), st.lists(st.integers(0, 300), max_size=12))
def test_skin_stream_any_split_gives_the_same_packets(stream, cuts):
    whole, split = sk.SkinStreamParser(SKIN_CELL_IDS), sk.SkinStreamParser(SKIN_CELL_IDS)
    expected = whole.feed(stream)
    assert _feed_all(split, stream, [c for c in cuts if c < len(stream)]) == expected
    assert split.counters() == whole.counters()


def test_skin_packet_cut_just_before_the_next_magic_counts_the_same_split_or_not():
    # A packet cut one byte short, the next one's magic starting in its last place: the
    # parser must see the byte after it before it calls the damage a truncation or a CRC
    # error, whether or not the stream is split right there (found by the test above).
    good = [sk.encode_packet(_skin_packet(cell=5, seq=k)) for k in range(3)]
    stream = good[0] + good[1][:-1] + good[2]
    whole, split = sk.SkinStreamParser(SKIN_CELL_IDS), sk.SkinStreamParser(SKIN_CELL_IDS)
    expected = whole.feed(stream)
    cut = 2 * sk.PACKET_SIZE  # just after the next packet's first magic byte
    assert _feed_all(split, stream, [cut]) == expected
    assert split.counters() == whole.counters()
    assert whole.counters()["truncated"] == 1


@FUZZ
@given(
    st.one_of(_skin_stream(), st.binary(max_size=400)),
    st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 7)), max_size=6),
)
def test_skin_stream_damage_never_raises(stream, flips):
    data = bytearray(stream)
    for position, bit in flips:
        if data:
            data[position % len(data)] ^= 1 << bit
    parser = sk.SkinStreamParser(SKIN_CELL_IDS)
    for packet in parser.feed(bytes(data)):
        assert packet.cell_id in SKIN_CELL_IDS
    tail = [_skin_packet(cell=5, seq=k) for k in range(2)]
    out = parser.feed(b"".join(sk.encode_packet(p) for p in tail))
    assert out[-1] == tail[-1]
    assert len(parser._buf) < sk.PACKET_SIZE
    packet = sk.SkinDatagramParser(SKIN_CELL_IDS).feed(bytes(data))
    if packet is not None:
        assert len(data) == sk.PACKET_SIZE and sk.packet_problem(bytes(data)) is None


# --- skin emulator: send on delta ----------------------------------------------------------


def test_send_on_delta_decisions():
    value = {"force": 1.0, "temp": 30.0}

    def cell(t):
        return (value["force"], 0.0, 0.0), (0.0, 0.0, 1.0), (value["temp"], 30.0)

    skin = EmulatedSkin({1: cell, 2: lambda t: ((0, 0, 0), (0, 0, 0), (20, 20))},
                        thresholds=Thresholds(0.02, 0.05, 0.1), heartbeat_ms=100)  # fmt: skip
    try:
        assert len(skin.tick(0.0)) == 2  # first sample: every cell reports
        assert skin.tick(0.004) == []
        value["force"] = 1.02  # 20 counts: not more than the threshold
        assert skin.tick(0.008) == []
        value["force"] = 1.021
        (message,) = skin.tick(0.012)
        packet = sk.unpack_packet(message)
        assert (packet.cell_id, packet.seq, packet.force[0]) == (1, 1, 1021)
        value["temp"] = 30.11  # 11 counts > 10
        assert [sk.unpack_packet(m).temp for m in skin.tick(0.016)] == [(3011, 3000)]
        assert skin.tick(0.096) == []
        heartbeat = [sk.unpack_packet(m) for m in skin.tick(0.100)]
        assert [p.cell_id for p in heartbeat] == [2]  # cell 1 sent at 0.016
        assert [sk.unpack_packet(m).cell_id for m in skin.tick(0.116)] == [1]
        skin.inject("bad_cell")
        skin.inject("bad_crc")
        value["force"] = 2.0
        stray, damaged = skin.tick(0.120)
        assert sk.unpack_packet(stray).cell_id == sk.BROADCAST_ID
        assert sk.packet_problem(damaged) == "crc_errors"
        assert skin.faults_sent == {"bad_cell": 1, "bad_crc": 1}
    finally:
        skin.stop()


def test_a_replayed_cell_sends_each_of_its_samples_once_at_its_own_time():
    """A Replay is the cell's send-on-delta output already: every sample goes out, even one
    within the threshold of the last, stamped with its own time and rounded to counts."""
    times = np.array([0.0, 0.0031, 0.05])
    values = np.array([[1.0, 0, 0, 0, 0, 1.0, 30.0, 30.0],
                       [1.0004, 0, 0, 0, 0, 1.0, 30.0, 30.0],  # 0.4 mN: under any threshold
                       [1.2, 0, 0, 0, 0, 0.5, 29.0, 30.0]])  # fmt: skip
    sampled = {"calls": 0}

    def cell(t):
        sampled["calls"] += 1
        return (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (30.0, 30.0)

    skin = EmulatedSkin({4: Replay(times, values), 5: cell})
    try:
        first = [sk.unpack_packet(m) for m in skin.tick(0.001, sample=False)]
        assert [(p.cell_id, p.timestamp_us, p.force) for p in first] == [(4, 0, (1000, 0, 0))]
        assert sampled["calls"] == 0  # not a sampling instant: the sampled cell waits
        rest = [sk.unpack_packet(m) for m in skin.tick(0.06)]
        assert [(p.cell_id, p.seq, p.timestamp_us) for p in rest] == [
            (4, 1, 3100), (4, 2, 50000), (5, 0, 60000)]  # fmt: skip
        assert rest[1].accel == (0, 0, 512) and rest[1].temp == (2900, 3000)
        assert [sk.unpack_packet(m).cell_id for m in skin.tick(1.0)] == [5]  # a heartbeat
    finally:
        skin.stop()
    with pytest.raises(ValueError, match="ascending"):
        Replay(times[::-1], values)


# --- end to end over a pty and UDP -----------------------------------------------------------


def _fingertip_source(t):
    """Fx, Fy constant per sensor; Fz moves (N)."""
    k = np.arange(4)[:, None]
    base = np.hstack([0.5 + k, -1.0 - k, 5.0 + k])
    return base + np.array([0.0, 0.0, 2.0 * np.sin(2 * np.pi * 3.0 * t)])


def test_daq_against_the_emulated_daq():
    emulator = EmulatedOptoForce(_fingertip_source, counter=65500).start()  # wraps mid-test
    samples = []
    daq = of.OptoForceDAQ(emulator.port, filter_code=of.FILTER_NONE, on_sample=samples.append)
    try:
        daq.start()
        assert daq.last_reply == of.ConfigReply(0)
        assert emulator.speed == of.SPEED_333_HZ and emulator.filter_code == of.FILTER_NONE
        configured_at = emulator.configs[-1][0]
        assert _wait(lambda: len(samples) > 60)
        got = list(samples)
        sent = _sent_frames(emulator)
        lsb = 1.0 / of.DEFAULT_SENSITIVITY
        checked = 0
        for sample in got:
            frame = sent[sample.counter]
            assert sample.forces.shape == (len(FINGERTIPS), 3) and sample.status.ok
            assert np.array_equal(sample.counts, frame.counts)
            assert np.allclose(sample.forces, frame.counts / of.DEFAULT_SENSITIVITY)
            if frame.t > configured_at:  # before, the power-on 15 Hz filter smooths it
                assert np.abs(sample.forces - _fingertip_source(frame.t)).max() <= lsb
                checked += 1
        assert checked > 50

        # Tare: the constant axes read zero, the moving one its change since then.
        assert daq.tare() == of.ConfigReply(0) and emulator.offset.any()
        tared_at = emulator.configs[-1][0]
        n = len(samples)
        assert _wait(lambda: len(samples) > n + 30)
        sent = _sent_frames(emulator)
        after = [s for s in samples[n:] if sent[s.counter].t > tared_at]
        assert after and all(np.abs(s.forces[:, :2]).max() <= lsb for s in after)
        for s in after:
            want = _fingertip_source(sent[s.counter].t) - emulator.offset * lsb
            assert np.abs(s.forces - want).max() <= lsb
        assert daq.untare().ok and not emulator.offset.any()

        # Faults: damaged frames are counted and skipped, the stream goes on.
        before = daq.counters()
        for fault, count in [("bad_checksum", 2), ("truncated", 2), ("garbage", 2)]:
            emulator.inject(fault, count)
        emulator.inject("overload")
        n = len(samples)
        assert _wait(lambda: len(samples) > n + 20)
        after = daq.counters()
        got = list(samples)
        log = emulator.sent_log()
        damaged = {f.counter for f in log if f.fault in ("bad_checksum", "truncated")}
        assert len(damaged) == 4 and not damaged & {s.counter for s in got}
        # A frame cut inside its header shows as a bad header, else as a bad checksum.
        rejected = ("checksum_errors", "bad_headers")
        assert sum(after[k] - before[k] for k in rejected) >= 4
        assert after["counter_gaps"] > before["counter_gaps"]
        assert after["bytes_discarded"] > before["bytes_discarded"]
        sent = {f.counter: f for f in log}
        for s in got[n:]:
            assert np.array_equal(s.counts, sent[s.counter].counts)
        delivered = {s.counter: s for s in got}
        garbage = [f.counter for f in log if f.fault == "garbage"]
        assert len(garbage) == 2 and all(c in delivered for c in garbage)
        (overload,) = [f.counter for f in log if f.fault == "overload"]
        assert delivered[overload].status.overload == ("Fz",)
        assert after["format_mismatch"] == 0 and after["read_errors"] == 0

        # Unplugged: counted, no traceback; the iterator ends.
        emulator.unplug()
        assert _wait(lambda: daq.lost)
        assert daq.counters()["read_errors"] == 1
        assert list(daq.samples()) == []
    finally:
        daq.close()
        emulator.stop()


def _sent_frames(emulator):
    return {f.counter: f for f in emulator.sent_log()}


def test_daq_iterator_single_sensor_and_overload_from_force():
    emulator = EmulatedOptoForce(lambda t: [[0.0, 0.0, 45.0]], n_sensors=1).start()
    try:
        with of.OptoForceDAQ(emulator.port, sensors=("thumb",), speed=of.SPEED_1000_HZ) as daq:
            got = []
            for sample in daq.samples(timeout=2.0):
                got.append(sample)
                if len(got) == 20:
                    break
            assert emulator.speed == of.SPEED_1000_HZ
            assert all(s.forces.shape == (1, 3) for s in got)
            assert got[-1].status.overload == ("Fz",)  # 45 N on a 40 N sensor
            assert got[-1].forces[0, 2] == pytest.approx(45.0, abs=0.01)
    finally:
        emulator.stop()


def test_daq_format_mismatch_and_bad_ports(tmp_path):
    emulator = EmulatedOptoForce(lambda t: [[1.0, 2.0, 3.0]], n_sensors=1).start()
    try:
        with of.OptoForceDAQ(emulator.port) as daq:  # expects the hand's 4 sensors
            assert _wait(lambda: daq.counters()["format_mismatch"] > 5)
            assert list(daq.samples(timeout=0.05)) == []
    finally:
        emulator.stop()
    missing = str(tmp_path / "ttyNOPE")
    with pytest.raises(SensorError) as error:
        of.OptoForceDAQ(missing).start()
    assert str(error.value) == "cannot open OptoForce DAQ port %s: No such file or directory" % (
        missing
    )
    with pytest.raises(ValueError, match="filter code"):
        of.OptoForceDAQ(missing, filter_code=9)


def _cell_source(cell):
    """Cells 1 and 2 are pressed with a ramp; the others stay constant."""

    def source(t):
        force = 0.2 * cell + (3.0 * t if cell <= 2 else 0.0)
        return (force, 0.1, 0.05), (0.0, 0.01 * cell, 1.0), (30.0 + cell, 29.5)

    return source


SKIN_SOURCES = {c: _cell_source(c) for c in SKIN_CELL_IDS}
THRESHOLDS = Thresholds(force_n=0.02, accel_g=0.05, temp_c=0.1)
HEARTBEAT_MS = 50.0


def _check_skin_samples(samples, emulator):
    log = emulator.sent_log()
    sent = {(p.packet.cell_id, p.packet.seq, p.packet.timestamp_us): p for p in log}
    by_cell = {}
    for s in samples:
        sent_packet = sent[(s.cell_id, s.seq, s.device_time_us)]
        assert sent_packet.fault is None
        want = sk.to_physical(sent_packet.packet, sk.DEFAULT_FORCE_COUNTS_PER_N)
        for got, expected in zip((s.forces, s.accel, s.temps), want, strict=True):
            assert np.allclose(got, expected)
        source = np.concatenate([np.ravel(v) for v in SKIN_SOURCES[s.cell_id](sent_packet.t)])
        assert np.abs(np.concatenate([s.forces, s.accel, s.temps]) - source).max() <= 0.006
        by_cell.setdefault(s.cell_id, []).append(s)
    # Send on delta: consecutive packets differ by more than a threshold, or the later one
    # is a heartbeat (device time, never host timing).
    limit = np.array([THRESHOLDS.force_n] * 3 + [THRESHOLDS.accel_g] * 3 + [THRESHOLDS.temp_c] * 2)
    on_delta = dict.fromkeys(SKIN_CELL_IDS, 0)
    for cell, cell_samples in by_cell.items():
        for a, b in zip(cell_samples, cell_samples[1:]):
            if b.seq != (a.seq + 1) & 0xFF:
                continue  # a damaged packet between them
            changed = np.abs(
                np.concatenate([b.forces - a.forces, b.accel - a.accel, b.temps - a.temps])
            )
            heartbeat = b.device_time_us - a.device_time_us >= HEARTBEAT_MS * 1000 - 1
            assert heartbeat or (changed > limit).any()
            on_delta[cell] += not heartbeat
    assert on_delta[1] > 0 and on_delta[2] > 0  # pressed cells send between heartbeats
    assert all(on_delta[c] == 0 for c in SKIN_CELL_IDS[2:])  # the others only heartbeat
    assert set(by_cell) == set(SKIN_CELL_IDS)


def _skin_faults(emulator, reader, received):
    n = len(received)
    for fault in ("bad_crc", "truncated", "bad_header", "bad_cell"):
        emulator.inject(fault)
    assert _wait(lambda: len(received) > n + 30 and not emulator._faults)
    counters = reader.counters()
    assert (counters["crc_errors"], counters["truncated"]) == (1, 1)
    assert (counters["bad_header"], counters["unknown_cell"]) == (1, 1)
    assert 1 <= counters["seq_gaps"] <= 3 and counters["bytes_discarded"] > 0
    assert emulator.faults_sent == dict.fromkeys(
        ("bad_crc", "truncated", "bad_header", "bad_cell"), 1
    )


def test_skin_reader_over_a_pty():
    emulator = EmulatedSkin(SKIN_SOURCES, thresholds=THRESHOLDS, heartbeat_ms=HEARTBEAT_MS)
    received = []
    reader = sk.SkinReader(port=emulator.port, on_sample=received.append)
    try:
        reader.start()
        emulator.start()
        assert _wait(lambda: len(received) > 60)
        _skin_faults(emulator, reader, received)
        _check_skin_samples(list(received), emulator)
        assert reader.counters()["packets_ok"] == len(received)
        emulator.unplug()
        assert _wait(lambda: reader.lost) and reader.counters()["read_errors"] == 1
    finally:
        reader.close()
        emulator.stop()


def test_skin_reader_over_udp():
    reader = sk.SkinReader(udp_bind=("127.0.0.1", 0)).start()
    emulator = EmulatedSkin(SKIN_SOURCES, transport="udp", udp_address=reader.udp_address,
                            thresholds=THRESHOLDS, heartbeat_ms=HEARTBEAT_MS)  # fmt: skip
    try:
        emulator.start()
        received = []
        for sample in reader.samples(timeout=2.0):
            received.append(sample)
            if len(received) == 60:
                break
        emulator.inject("bad_crc")
        emulator.inject("truncated")
        emulator.inject("bad_header")
        emulator.inject("bad_cell")
        for sample in reader.samples(timeout=2.0):
            received.append(sample)
            if len(received) == 100:
                break
        counters = reader.counters()
        assert (counters["crc_errors"], counters["truncated"]) == (1, 1)
        assert (counters["bad_header"], counters["unknown_cell"]) == (1, 1)
        assert 1 <= counters["seq_gaps"] <= 3 and counters["bytes_discarded"] > 0
        emulator.stop()
        received += list(reader.samples(timeout=0.2))
        _check_skin_samples(received, emulator)
        intact = [p for p in emulator.sent_log() if p.fault is None]
        assert len(received) == len(intact)  # nothing lost on the loopback
    finally:
        reader.close()
        emulator.stop()


def test_skin_reader_bad_ports(tmp_path):
    missing = str(tmp_path / "ttySKIN")
    with pytest.raises(SensorError, match="cannot open skin adapter port .*No such file"):
        sk.SkinReader(port=missing).start()
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(SensorError) as error:
            sk.SkinReader(udp_bind=taken.getsockname()).start()
        assert "cannot bind skin UDP socket" in str(error.value) and "\n" not in str(error.value)
    finally:
        taken.close()
    with pytest.raises(SensorError, match="must be"):
        sk.SkinReader(udp_bind="localhost:5000").start()
