"""Property tests: everything the protocol encodes decodes back, under any chunking."""

import binascii
import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from neurohand.link.spikelog import read_log
from shared_protocol import cobs, frames, messages, spikes
from shared_protocol import constants as C
from shared_protocol.crc16 import crc16
from shared_protocol.reader import FrameReader
from shared_protocol.sender import FrameSender, SpikeWindow


@given(st.binary(max_size=1200))
def test_cobs_round_trip(data):
    out = bytearray(cobs.encoded_size_max(len(data)))
    end = cobs.encode_into(data, len(data), out)
    assert 0 not in out[:end]
    back = bytearray(end)
    assert bytes(back[: cobs.decode_into(out, 0, end, back)]) == data


@given(st.binary(max_size=600))
def test_crc16_matches_crc_hqx(data):
    assert crc16(data) == binascii.crc_hqx(data, 0xFFFF)


@st.composite
def spike_windows(draw):
    window = draw(st.integers(1, C.MAX_WINDOW_TICKS))
    n_neurons = draw(st.integers(0, 70))
    density = draw(st.sampled_from([0.0, 0.02, 0.2, 0.7, 1.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    raster = np.random.default_rng(seed).random((n_neurons, window)) < density
    t0 = draw(st.integers(0, 2**32 - 1))
    return window, raster, t0


def _hello(n_neurons, window, tick_us=1000, session=1, now_ticks=0):
    sensors = [(C.SENSOR_BENDLABS_1AXIS, 0, "s")]
    return messages.Hello(
        session, now_ticks, tick_us, window, (0, 1, 0), 150000, b"", sensors,
        [(0, C.AFFERENT_IA)] * n_neurons, [],
    )  # fmt: skip


@settings(max_examples=150, deadline=None)
@given(spike_windows())
def test_spike_window_round_trip(case):
    window, raster, t0 = case
    n_neurons = raster.shape[0]
    log = bytearray()
    sender = FrameSender(lambda buf, n: log.extend(buf[:n]))
    sender.send_hello(_hello(n_neurons, window, now_ticks=t0 & 0xFFFFFFFF))
    spike_window = SpikeWindow(n_neurons, window)
    for neuron, offset in sorted(zip(*np.nonzero(raster)), key=lambda x: x[1]):
        assert spike_window.add(int(neuron), int(offset))
    sender.send_spikes(t0, spike_window)
    for decoder in ("portable", "fast"):
        decoded = read_log(bytes(log), decoder)
        assert decoded.counters["frames_ok"] == sender.frames_sent
        neuron, offset = np.nonzero(raster)
        assert decoded.neuron.tolist() == neuron.tolist()
        assert (decoded.tick - t0).tolist() == offset.tolist()


def test_worst_case_window_fits_one_frame_group():
    for window in (1, 2, 7, 20, 64, 200, C.MAX_WINDOW_TICKS):
        group = spikes.max_neurons_per_frame(window)
        assert group >= 1
        for density in (1.0, 0.5, 0.05):
            rng = np.random.default_rng(window)
            spike_window = SpikeWindow(group, window)
            for offset in range(window):
                for neuron in range(group):
                    if rng.random() < density:
                        spike_window.add(neuron, offset)
            sizes = []
            FrameSender(lambda buf, n, sizes=sizes: sizes.append(n)).send_spikes(0, spike_window)
            assert len(sizes) == 1 and sizes[0] <= C.MAX_WIRE


def test_many_neurons_split_into_subset_frames():
    n_neurons, window = 100, 20
    group = spikes.max_neurons_per_frame(window)
    spike_window = SpikeWindow(n_neurons, window)
    for neuron in range(n_neurons):
        spike_window.add(neuron, neuron % window)
    log = bytearray()
    sender = FrameSender(lambda buf, n: log.extend(buf[:n]))
    sender.send_hello(_hello(n_neurons, window))
    sender.send_spikes(0, spike_window)
    assert sender.frames_sent == 1 + -(-n_neurons // group)
    decoded = read_log(bytes(log))
    assert decoded.neuron.tolist() == list(range(n_neurons))


def test_second_spike_in_a_tick_is_merged():
    spike_window = SpikeWindow(2, 20)
    assert spike_window.add(0, 3)
    assert not spike_window.add(0, 3)
    assert spike_window.merged == 1 and spike_window.total() == 1


names = st.text(st.characters(blacklist_categories=("Cs",)), max_size=8).filter(
    lambda s: len(s.encode()) <= 20
)
f32 = st.floats(width=32, allow_nan=False)


@st.composite
def hellos(draw):
    n_sensors = draw(st.integers(1, 6))
    sensors = [
        (draw(st.integers(0, 255)), draw(st.integers(0, 255)), draw(names))
        for _ in range(n_sensors)
    ]
    neurons = draw(
        st.lists(st.tuples(st.integers(0, n_sensors - 1), st.integers(0, 255)), max_size=40)
    )
    raw = draw(
        st.lists(st.tuples(st.integers(0, n_sensors - 1), st.integers(0, 255), f32), max_size=12)
    )
    return messages.Hello(
        draw(st.integers(0, 0xFFFF)), draw(st.integers(0, 2**32 - 1)),
        draw(st.integers(1, 2**32 - 1)), draw(st.integers(1, C.MAX_WINDOW_TICKS)),
        draw(st.tuples(*[st.integers(0, 255)] * 3)), draw(st.integers(0, 2**32 - 1)),
        draw(st.binary(max_size=C.MAX_DEVICE_ID)), sensors, neurons, raw,
        draw(st.integers(0, 255)),
    )  # fmt: skip


def _through_frame(frame_type, payload):
    got = []
    wire = frames.build(frame_type, 7, payload)
    FrameReader(lambda t, s, body, n: got.append(bytes(body[2 : 2 + n]))).feed(wire)
    assert got == [payload]
    return payload


@given(hellos())
def test_hello_round_trip(hello):
    buf = bytearray(C.MAX_PAYLOAD)
    end = messages.pack_hello(hello, buf, 0)
    payload = _through_frame(C.HELLO, bytes(buf[:end]))
    assert messages.unpack_hello(payload, 0, len(payload)) == hello


@given(
    st.lists(
        st.integers(0, 2**32 - 1), min_size=len(C.STATUS_COUNTERS), max_size=len(C.STATUS_COUNTERS)
    ),
    st.lists(st.tuples(st.integers(0, 255), st.integers(0, 0xFFFF)), max_size=20),
)
def test_status_round_trip(counts, sensors):
    status = messages.Status(sensors, **dict(zip(C.STATUS_COUNTERS, counts)))
    buf = bytearray(C.MAX_PAYLOAD)
    payload = _through_frame(C.STATUS, bytes(buf[: messages.pack_status(status, buf, 0)]))
    assert messages.unpack_status(payload, 0, len(payload)) == status


@given(st.integers(0, 0xFFFF), st.integers(1, 10), st.data())
def test_raw_round_trip(t0, n_channels, data):
    n = data.draw(st.integers(0, 10))
    dts = data.draw(st.lists(st.integers(0, 0xFFFF), min_size=n, max_size=n))
    values = data.draw(
        st.lists(st.integers(-32768, 32767), min_size=n * n_channels, max_size=n * n_channels)
    )
    buf = bytearray(C.MAX_PAYLOAD)
    end = messages.pack_raw(buf, 0, t0, dts, values, n_channels)
    payload = _through_frame(C.RAW, bytes(buf[:end]))
    t, d, v = messages.unpack_raw(payload, 0, len(payload))
    assert (t, d) == (t0, dts)
    assert [x for row in v for x in row] == values


@given(st.sampled_from(sorted(C.COMMAND_ARG_FORMATS)), st.data())
def test_command_round_trip(command, data):
    fmt = C.COMMAND_ARG_FORMATS[command]
    args = []
    for code in fmt[1:]:
        if code == "f":
            args.append(data.draw(f32))
        else:
            bits = 8 * struct.calcsize("<" + code)
            args.append(data.draw(st.integers(0, 2**bits - 1)))
    buf = bytearray(16)
    payload = _through_frame(C.COMMAND, bytes(buf[: messages.pack_command(buf, 0, command, *args)]))
    assert messages.unpack_command(payload, 0, len(payload)) == (command, tuple(args))


@given(
    st.integers(0, 255), st.sampled_from(sorted(C.COMMAND_ARG_FORMATS)), st.integers(0, 3),
    st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1),
)  # fmt: skip
def test_ack_round_trip(command_seq, command, result, token, device_us):
    ping = command == C.CMD_PING and result == C.ACK_OK
    ack = messages.Ack(command_seq, command, result, token if ping else 0, device_us if ping else 0)
    buf = bytearray(16)
    payload = _through_frame(C.ACK, bytes(buf[: messages.pack_ack(ack, buf, 0)]))
    assert messages.unpack_ack(payload, 0, len(payload)) == ack


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 97), min_size=1, max_size=50))
def test_any_chunking_gives_the_same_frames(chunk_sizes):
    wire = b"".join(frames.build(C.RAW, i, bytes([i]) * (i * 7 % 300)) for i in range(30))
    whole, parts = [], []
    FrameReader(lambda t, s, body, n: whole.append((t, s, bytes(body[: n + 2])))).feed(wire)
    reader = FrameReader(lambda t, s, body, n: parts.append((t, s, bytes(body[: n + 2]))))
    i = k = 0
    while i < len(wire):
        size = chunk_sizes[k % len(chunk_sizes)]
        reader.feed(wire[i : i + size])
        i += size
        k += 1
    assert parts == whole and len(whole) == 30
