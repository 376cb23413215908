"""Regenerate shared_protocol/vectors/*.json (CPython).

    python tests/make_vectors.py

The vectors are golden: once committed, every implementation (CPython, MicroPython, the C fast
path, and anyone's independent decoder) must reproduce them. Regenerate only for a deliberate
protocol change, together with a version bump. The CRC and COBS cases carry the published
reference values, not values computed here.
"""

import json
import random
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from protocol_vectors import (  # noqa: E402
    SESSION_FIELDS,
    encode_spikes_payload,
    message_from_fields,
)

from shared_protocol import cobs, frames, messages  # noqa: E402
from shared_protocol import constants as C  # noqa: E402
from shared_protocol.crc16 import crc16  # noqa: E402
from shared_protocol.session import decode_log  # noqa: E402

OUT = ROOT / "shared_protocol" / "vectors"

# CRC-16/CCITT-FALSE check value (Greg Cook's CRC catalogue) and simple cases.
CRC_CASES = [
    {"name": "check", "data": b"123456789".hex(), "crc": 0x29B1},
    {"name": "empty", "data": "", "crc": 0xFFFF},
    {"name": "one zero byte", "data": "00", "crc": 0xE1F0},
    {"name": "A", "data": "41", "crc": 0xB915},
]

# COBS examples from Cheshire and Baker's paper as tabulated on Wikipedia.
COBS_CASES = [
    {"name": "empty", "data": "", "encoded": "01"},
    {"name": "00", "data": "00", "encoded": "0101"},
    {"name": "00 00", "data": "0000", "encoded": "010101"},
    {"name": "00 11 00", "data": "001100", "encoded": "01021101"},
    {"name": "11 22 00 33", "data": "11220033", "encoded": "0311220233"},
    {"name": "11 22 33 44", "data": "11223344", "encoded": "0511223344"},
    {"name": "11 00 00 00", "data": "11000000", "encoded": "0211010101"},
    {
        "name": "01..FE (254 bytes)",
        "data": bytes(range(1, 255)).hex(),
        "encoded": "ff" + bytes(range(1, 255)).hex(),
    },
    {
        "name": "00..FE (255 bytes)",
        "data": bytes(range(0, 255)).hex(),
        "encoded": "01ff" + bytes(range(1, 255)).hex(),
    },
    {
        "name": "01..FF (255 bytes)",
        "data": bytes(range(1, 256)).hex(),
        "encoded": "ff" + bytes(range(1, 255)).hex() + "02ff",
    },
    {
        "name": "02..FF 00 (255 bytes)",
        "data": (bytes(range(2, 256)) + b"\x00").hex(),
        "encoded": "ff" + bytes(range(2, 256)).hex() + "0101",
    },
    {
        "name": "03..FF 00 01 (255 bytes)",
        "data": (bytes(range(3, 256)) + b"\x00\x01").hex(),
        "encoded": "fe" + bytes(range(3, 256)).hex() + "0201",
    },
]


def spike_cases():
    rng = random.Random(7)
    cases = [
        {"name": "empty window", "n_neurons": 10, "window": 20, "t0": 0, "spikes": []},
        {
            "name": "worked example (SPEC.md)",
            "n_neurons": 3,
            "window": 20,
            "t0": 1000,
            "spikes": [[0, 3], [0, 11], [2, 0], [2, 19]],
        },
        {
            "name": "full window",
            "n_neurons": 2,
            "window": 20,
            "t0": 65535,
            "spikes": [[0, p] for p in range(20)] + [[1, 5]],
        },
        {"name": "window of one tick", "n_neurons": 4, "window": 1, "t0": 7, "spikes": [[1, 0]]},
        {
            "name": "longest window",
            "n_neurons": 2,
            "window": 256,
            "t0": 70000,
            "spikes": [[0, 0], [0, 255], [1, 128]],
        },
        {
            "name": "neuron subset",
            "n_neurons": 100,
            "window": 20,
            "t0": 40,
            "first": 32,
            "count": 32,
            "spikes": [[33, 2], [40, 0], [40, 1], [63, 19]],
        },
    ]
    for k in range(4):
        n, w = 10, 20
        rates = [rng.uniform(0.02, 0.3) for _ in range(n)]
        spikes = [[i, t] for i in range(n) for t in range(w) if rng.random() < rates[i]]
        cases.append(
            {
                "name": "reference-like %d" % k,
                "n_neurons": n,
                "window": w,
                "t0": k * 20,
                "spikes": spikes,
            }
        )
    for case in cases:
        case.setdefault("first", 0)
        case.setdefault("count", case["n_neurons"] - case["first"])
        case["payload"] = encode_spikes_payload(case).hex()
    return cases


HELLO_FIELDS = {
    "session": 0xBEEF,
    "now_ticks": 123456,
    "tick_us": 1000,
    "window_ticks": 20,
    "firmware": [0, 1, 0],
    "sample_rate_mhz": 150000,
    "device_id": "246f28a1b2c3",
    "sensors": [
        [C.SENSOR_BENDLABS_1AXIS, 0, "thumb"],
        [C.SENSOR_BENDLABS_1AXIS, 1, "index"],
    ],
    "neurons": [[0, C.AFFERENT_IA], [0, C.AFFERENT_II], [1, C.AFFERENT_IA], [1, C.AFFERENT_II]],
    "raw_channels": [[0, C.QTY_ANGLE_DEG, 0.015625], [0, C.QTY_STRETCH_MM, 0.015625]],
    "protocol_minor": 0,
}

STATUS_FIELDS = {
    "now_ticks": 4000000000,
    "samples": 1500,
    "missed_samples": 2,
    "spikes": 16000,
    "spikes_dropped": 3,
    "frames": 512,
    "queue_overflows": 1,
    "rx_errors": 0,
    "sensors": [[C.SENSOR_OK, 0], [C.SENSOR_FAULTED, 4]],
}


def frame_cases():
    cases = [
        {"name": "HELLO", "type": C.HELLO, "seq": 0, "fields": HELLO_FIELDS},
        {"name": "STATUS", "type": C.STATUS, "seq": 17, "fields": STATUS_FIELDS},
        {
            "name": "RAW",
            "type": C.RAW,
            "seq": 255,
            "fields": {
                "t0": 1000,
                "dts": [0, 7],
                "values": [[640, -64], [C.RAW_MISSING, 32767]],
                "n_channels": 2,
            },
        },
        {
            "name": "ACK of a PING",
            "type": C.ACK,
            "seq": 3,
            "fields": {
                "command_seq": 9,
                "command": C.CMD_PING,
                "result": C.ACK_OK,
                "token": 0xDEADBEEF,
                "device_us": 1234567,
            },
        },
        {
            "name": "ACK refused",
            "type": C.ACK,
            "seq": 4,
            "fields": {
                "command_seq": 10,
                "command": C.CMD_START,
                "result": C.ACK_REFUSED,
                "token": 0,
                "device_us": 0,
            },
        },
    ]
    command_args = {
        C.CMD_START: [],
        C.CMD_STOP: [],
        C.CMD_RAW: [1],
        C.CMD_SAMPLE_RATE: [150000],
        C.CMD_ENCODER_PARAM: [2, 0.5],
        C.CMD_PING: [0x01020304],
        C.CMD_HELLO: [],
        C.CMD_STATUS: [],
        C.CMD_SEED: [42],
        C.CMD_RESET: [],
    }
    for command, args in command_args.items():
        cases.append(
            {
                "name": "COMMAND " + C.COMMAND_NAMES[command],
                "type": C.COMMAND,
                "seq": command,
                "fields": {"command": command, "args": args},
            }
        )
    cases.append(
        {
            "name": "SESSION (protocol 1.1)",
            "type": C.SESSION,
            "seq": 1,
            "fields": _session_fields(HELLO_FIELDS),
        }  # fmt: skip
    )
    cases.append({"name": "SPIKES, empty window", "type": C.SPIKES, "seq": 1, "payload": "0000"})
    cases.append(
        {
            "name": "SPIKES worked example (SPEC.md)",
            "type": C.SPIKES,
            "seq": 5,
            "payload": "e80319db0d00",
        }
    )
    cases.append(
        {"name": "payload needing two COBS blocks", "type": 9, "seq": 0, "payload": "11" * 300}
    )
    for case in cases:
        if "fields" in case:
            case["payload"] = message_from_fields(case["type"], case["fields"]).hex()
        case["wire"] = frames.build(case["type"], case["seq"], bytes.fromhex(case["payload"])).hex()
    return cases


def _session_fields(hello_fields, **changes):
    """The fields of the SESSION frame that abbreviates the HELLO of hello_fields."""
    hello = message_from_fields(C.HELLO, hello_fields)
    fields = dict(hello_fields, n_neurons=len(hello_fields["neurons"]),
                  layout=messages.layout_crc(hello, 0, len(hello)))  # fmt: skip
    fields.update(changes)
    return {name: fields[name] for name in SESSION_FIELDS}


def _hello(session):
    fields = dict(HELLO_FIELDS, session=session, now_ticks=1000)
    return bytes.fromhex(message_from_fields(C.HELLO, fields).hex())


def _spikes(t0, spikes):
    case = {"n_neurons": 4, "window": 20, "t0": t0, "first": 0, "count": 4, "spikes": spikes}
    return encode_spikes_payload(case)


def stream_cases():
    hello_a = frames.build(C.HELLO, 0, _hello(1))
    s1 = frames.build(C.SPIKES, 1, _spikes(1000, [[0, 1], [3, 19]]))
    s2 = frames.build(C.SPIKES, 2, _spikes(1020, [[1, 0], [2, 5], [2, 6]]))
    s3 = frames.build(C.SPIKES, 3, _spikes(1040, [[0, 10]]))
    status = frames.build(
        C.STATUS, 4, message_from_fields(C.STATUS, dict(STATUS_FIELDS, now_ticks=1050))
    )
    s4 = frames.build(C.SPIKES, 5, _spikes(1060, [[3, 3]]))
    clean = hello_a + s1 + s2 + s3 + status + s4

    flipped = bytearray(clean)
    flipped[len(hello_a) + len(s1) + 3] ^= 0x10  # inside s2
    hello_b = frames.build(C.HELLO, 0, _hello(2))
    # After the reset: a STATUS moves the clock past 2**16 ticks; the SPIKES frame that
    # follows carries only the low 16 bits of its time and must be unwrapped to 70020.
    status_b = frames.build(
        C.STATUS, 1, message_from_fields(C.STATUS, dict(STATUS_FIELDS, now_ticks=70000))
    )
    unwrapped = frames.build(C.SPIKES, 2, _spikes(70020, [[0, 0], [1, 19]]))
    bad_version = _other_version(C.SPIKES, 6, _spikes(1080, [[0, 0]]), version=2)
    unknown = frames.build(12, 7, b"future")
    malformed = frames.build(C.SPIKES, 8, _spikes(1100, [[0, 0]]) + b"\x00")

    # HELLO just before the device's u32 tick counter wraps, STATUS just after it.
    hello_late = frames.build(
        C.HELLO,
        0,
        message_from_fields(C.HELLO, dict(HELLO_FIELDS, session=3, now_ticks=2**32 - 300)),
    )
    status_wrapped = frames.build(
        C.STATUS, 1, message_from_fields(C.STATUS, dict(STATUS_FIELDS, now_ticks=200))
    )
    after_wrap = frames.build(C.SPIKES, 2, _spikes(220, [[2, 4]]))
    clock_wrap = hello_late + status_wrapped + after_wrap

    # The device restarts and its first HELLO is lost: time runs backwards, so the receiver
    # waits for the new session's HELLO (here the periodic one, seq 4) before reading SPIKES.
    r1 = frames.build(C.SPIKES, 1, _spikes(0, [[0, 3]]))
    r2 = frames.build(C.SPIKES, 2, _spikes(20, [[1, 3]]))
    r_status = frames.build(
        C.STATUS, 3, message_from_fields(C.STATUS, dict(STATUS_FIELDS, now_ticks=45))
    )
    hello_c = frames.build(
        C.HELLO, 4, message_from_fields(C.HELLO, dict(HELLO_FIELDS, session=4, now_ticks=50))
    )
    r5 = frames.build(C.SPIKES, 5, _spikes(60, [[2, 2]]))
    unannounced = hello_a + s1 + s2 + r1 + r2 + r_status + hello_c + r5

    # The same, but the new session's first intact frames carry no time (ACKs of pings), and
    # an ACK of the old session came just before the reset: the receiver places the restart
    # among them by their rising seqs (new session: seq 2 and 3 seen, 0 and 1 lost).
    def ack(seq):
        fields = {"command_seq": seq, "command": C.CMD_PING, "result": C.ACK_OK,
                  "token": seq, "device_us": 1000 * seq}  # fmt: skip
        return frames.build(C.ACK, seq, message_from_fields(C.ACK, fields))

    hello_d = frames.build(
        C.HELLO, 4, message_from_fields(C.HELLO, dict(HELLO_FIELDS, session=5, now_ticks=50))
    )
    restart_after_acks = (
        hello_a + s1 + s2 + ack(3) + ack(2) + frames.build(C.SPIKES, 3, _spikes(0, [[0, 3]]))
        + hello_d + frames.build(C.SPIKES, 5, _spikes(60, [[2, 2]]))
    )  # fmt: skip

    # SPEC 1.5: after a detected restart the next HELLO starts a session even with the old
    # id; SPEC 1.5 and 2.1: a HELLO repeating the session id with other parameters starts
    # none, and the frames after it are read with its parameters (here a 10-tick window).
    def hello_at(seq, session, now_ticks, **fields):
        fields = dict(HELLO_FIELDS, session=session, now_ticks=now_ticks, **fields)
        return frames.build(C.HELLO, seq, message_from_fields(C.HELLO, fields))

    same_id_after_restart = (
        hello_at(0, 7, 1000) + frames.build(C.SPIKES, 1, _spikes(1000, []))
        + frames.build(C.SPIKES, 2, _spikes(20, [])) + hello_at(3, 7, 30)
        + frames.build(C.SPIKES, 4, _spikes(40, [[1, 2]]))
    )  # fmt: skip
    narrow = {"n_neurons": 4, "window": 10, "t0": 1020, "first": 0, "count": 4,
              "spikes": [[0, 9], [3, 0]]}  # fmt: skip
    new_parameters = (
        hello_at(0, 1, 1000) + s1 + hello_at(2, 1, 1015, window_ticks=10)
        + frames.build(C.SPIKES, 3, encode_spikes_payload(narrow))
    )  # fmt: skip

    # Protocol 1.1, SPEC 2.7: SESSION frames. A reset whose HELLO (seq 0) is lost is followed
    # from the SESSION after it, with the layout of the HELLO before the reset; one of an
    # unknown layout ends the session until a HELLO; one of the current session moves its
    # clock; a new session's first frame seen at seq 3 charges seqs 0..2 as lost.
    def session_at(seq, **changes):
        fields = _session_fields(dict(HELLO_FIELDS, now_ticks=1000), **changes)
        return frames.build(C.SESSION, seq, message_from_fields(C.SESSION, fields))

    followed = (
        hello_a + s1 + s2 + session_at(1, session=2, now_ticks=5)
        + frames.build(C.SPIKES, 2, _spikes(20, [[1, 4]]))
    )  # fmt: skip
    unknown_layout = (
        hello_a + s1 + session_at(0, session=9, now_ticks=0, layout=0x1234)
        + frames.build(C.SPIKES, 1, _spikes(0, [[0, 0]])) + hello_at(2, 9, 10)
        + frames.build(C.SPIKES, 3, _spikes(20, [[2, 7]]))
    )  # fmt: skip
    current = hello_a + s1 + session_at(2, session=1, now_ticks=1030) + s3
    late_hello = hello_a + s1 + s2 + hello_at(3, 2, 0) + frames.build(C.SPIKES, 4, _spikes(0, []))
    session_first = (
        session_at(5, session=1) + hello_at(9, 1, 1000) + frames.build(C.SPIKES, 10, _spikes(
            1000, [[3, 1]]))
    )  # fmt: skip
    # Before any HELLO: two SESSION frames of unknown layout with different ids are a reset
    # between them (seq 0 of the second session lost), and the HELLO of the second follows.
    reset_before_hello = (
        session_at(5, session=1, layout=0x1234) + session_at(1, session=2, layout=0x1234)
        + hello_at(2, 2, 1000) + frames.build(C.SPIKES, 3, _spikes(1000, [[1, 1]]))
    )  # fmt: skip

    # A restart whose new clock reads later in 16 bits (the old session was past 32768 ticks):
    # 25516 ticks in one frame is more than one frame's windows allow, so the receiver stops
    # reading SPIKES until the new session's SESSION frame (SPEC 1.5).
    later_clock = (
        hello_at(0, 1, 40000) + frames.build(C.SPIKES, 1, _spikes(40000, []))
        + frames.build(C.SPIKES, 2, _spikes(40020, [[0, 1]]))
        + frames.build(C.SPIKES, 1, _spikes(0, [[1, 1]]))
        + session_at(2, session=2, now_ticks=10) + frames.build(C.SPIKES, 3, _spikes(20, [[2, 2]]))
    )  # fmt: skip

    streams = [
        ("clean", clean),
        ("bit flip in a SPIKES frame", bytes(flipped)),
        ("garbage before the first frame", bytes(range(1, 40)) + b"\x00" + clean),
        ("truncated last frame", clean[:-5]),
        ("device reset: a new session", hello_a + s1 + s2 + hello_b + status_b + unwrapped),
        ("oversize run", b"\x55" * 600 + b"\x00" + clean),
        ("idle delimiters", b"\x00\x00" + hello_a + b"\x00" + s1 + b"\x00\x00" + s2),
        ("spikes before any HELLO", s1 + s2 + hello_a + s3),
        (
            "other version, unknown type, malformed payload",
            clean + bad_version + unknown + malformed,
        ),
        ("lost frames", hello_a + s1 + s4),
        ("the 32-bit device clock wraps", clock_wrap),
        ("device restart whose HELLO was lost", unannounced),
        ("restart whose HELLO was lost, first seen in ACKs", restart_after_acks),
        (
            "COBS-valid run decoding to more than MAX_BODY",
            b"\x01" * C.MAX_ENCODED + b"\x00" + clean,  # 510 codes 01: 509 zero bytes
        ),
        ("empty", b""),
        ("a HELLO with the old session id after a detected restart", same_id_after_restart),
        ("a HELLO of the same session with other parameters", new_parameters),
        (
            "a SPIKES frame too short for t0, before any HELLO",
            frames.build(C.SPIKES, 0, b"\x01") + hello_a + s1,
        ),
        ("a run past MAX_ENCODED at the end of the log", clean + b"\x55" * 600),
        ("a reset followed from its SESSION frame (1.1)", followed),
        ("a SESSION frame of an unknown layout (1.1)", unknown_layout),
        ("a SESSION frame of the current session (1.1)", current),
        ("a new session first seen at seq 3", late_hello),
        ("a SESSION frame before any HELLO (1.1)", session_first),
        ("a reset seen in SESSION frames before any HELLO (1.1)", reset_before_hello),
        ("a restart whose new clock reads later", later_clock),
    ]
    cases = []
    for name, wire in streams:
        counters, session, neuron, tick, _ = decode_log(wire)
        cases.append(
            {
                "name": name,
                "wire": wire.hex(),
                "counters": counters,
                "spikes": [[a, b, c] for a, b, c in zip(session, neuron, tick)],
            }
        )
    return cases


def _other_version(frame_type, seq, payload, version):
    """A frame of another protocol version, with a valid CRC."""
    body = bytearray([(version << 4) | frame_type, seq]) + payload
    crc = crc16(body)
    body += bytes([crc & 0xFF, crc >> 8])
    out = bytearray(cobs.encoded_size_max(len(body)))
    return bytes(out[: cobs.encode_into(body, len(body), out)]) + b"\x00"


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    sets = {
        "crc16": CRC_CASES,
        "cobs": COBS_CASES,
        "spikes": spike_cases(),
        "frames": frame_cases(),
        "streams": stream_cases(),
    }
    for name, cases in sets.items():
        doc = {"protocol_version": C.PROTOCOL_VERSION, "cases": cases}
        (OUT / (name + ".json")).write_text(json.dumps(doc, indent=1) + "\n")
        print("wrote %d %s vectors" % (len(cases), name))


if __name__ == "__main__":
    main()
