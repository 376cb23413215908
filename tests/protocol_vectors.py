"""Checks the shared protocol against the golden vectors in shared_protocol/vectors/.

Portable: pytest imports it under CPython (tests/test_vectors.py), and the MicroPython unix
port runs it as a script (micropython tests/protocol_vectors.py VECTOR_DIR), printing
"N passed, M failed". Both interpreters must reproduce every vector byte for byte.
"""

import json
import sys
from array import array
from binascii import hexlify, unhexlify

from shared_protocol import cobs, frames, messages, spikes
from shared_protocol.constants import (
    ACK,
    COMMAND,
    HEADER_SIZE,
    HELLO,
    RAW,
    SESSION,
    STATUS,
    STATUS_COUNTERS,
)
from shared_protocol.crc16 import crc16
from shared_protocol.reader import FrameReader
from shared_protocol.session import SessionDecoder

VECTOR_FILES = ("crc16", "cobs", "spikes", "frames", "streams")


def hexstr(data):
    return hexlify(bytes(data)).decode()


# --- messages <-> JSON fields ---------------------------------------------------------

SESSION_FIELDS = ("session", "now_ticks", "tick_us", "window_ticks", "n_neurons",
                  "sample_rate_mhz", "layout")  # fmt: skip


def message_from_fields(frame_type, f):
    """Build the payload bytes of a HELLO/SESSION/STATUS/RAW/COMMAND/ACK from its JSON
    fields."""
    buf = bytearray(600)
    if frame_type == HELLO:
        hello = messages.Hello(
            f["session"],
            f["now_ticks"],
            f["tick_us"],
            f["window_ticks"],
            f["firmware"],
            f["sample_rate_mhz"],
            unhexlify(f["device_id"]),
            [tuple(s) for s in f["sensors"]],
            [tuple(n) for n in f["neurons"]],
            [tuple(r) for r in f["raw_channels"]],
            f["protocol_minor"],
        )
        end = messages.pack_hello(hello, buf, 0)
    elif frame_type == SESSION:
        session = messages.Session(*[f[name] for name in SESSION_FIELDS])
        end = messages.pack_session(session, buf, 0)
    elif frame_type == STATUS:
        counters = {name: f[name] for name in STATUS_COUNTERS}
        status = messages.Status([tuple(s) for s in f["sensors"]], **counters)
        end = messages.pack_status(status, buf, 0)
    elif frame_type == RAW:
        flat = []
        for row in f["values"]:
            flat.extend(row)
        end = messages.pack_raw(buf, 0, f["t0"], f["dts"], flat, f["n_channels"])
    elif frame_type == COMMAND:
        end = messages.pack_command(buf, 0, f["command"], *f["args"])
    elif frame_type == ACK:
        ack = messages.Ack(f["command_seq"], f["command"], f["result"], f["token"], f["device_us"])
        end = messages.pack_ack(ack, buf, 0)
    else:
        raise ValueError("no fields for frame type %d" % frame_type)
    return bytes(buf[:end])


def fields_of(frame_type, payload):
    """Parse a payload back into the JSON field form."""
    n = len(payload)
    if frame_type == HELLO:
        h = messages.unpack_hello(payload, 0, n)
        return {
            "session": h.session,
            "now_ticks": h.now_ticks,
            "tick_us": h.tick_us,
            "window_ticks": h.window_ticks,
            "firmware": list(h.firmware),
            "sample_rate_mhz": h.sample_rate_mhz,
            "device_id": hexstr(h.device_id),
            "sensors": [list(s) for s in h.sensors],
            "neurons": [list(x) for x in h.neurons],
            "raw_channels": [list(r) for r in h.raw_channels],
            "protocol_minor": h.protocol_minor,
        }
    if frame_type == SESSION:
        session = messages.unpack_session(payload, 0, n)
        return {name: getattr(session, name) for name in SESSION_FIELDS}
    if frame_type == STATUS:
        s = messages.unpack_status(payload, 0, n)
        fields = {name: getattr(s, name) for name in STATUS_COUNTERS}
        fields["sensors"] = [list(x) for x in s.sensors]
        return fields
    if frame_type == RAW:
        t0, dts, values = messages.unpack_raw(payload, 0, n)
        n_channels = len(values[0]) if values else payload[3]
        return {"t0": t0, "dts": dts, "values": [list(v) for v in values], "n_channels": n_channels}
    if frame_type == COMMAND:
        command, args = messages.unpack_command(payload, 0, n)
        return {"command": command, "args": list(args)}
    if frame_type == ACK:
        a = messages.unpack_ack(payload, 0, n)
        return {
            "command_seq": a.command_seq,
            "command": a.command,
            "result": a.result,
            "token": a.token,
            "device_us": a.device_us,
        }
    raise ValueError("no fields for frame type %d" % frame_type)


# --- spikes ------------------------------------------------------------------------------


def spike_arrays(n_neurons, window, spike_list):
    counts = array("H", [0] * n_neurons)  # SpikeWindow's layout
    positions = bytearray(n_neurons * window)
    for neuron, pos in spike_list:
        positions[neuron * window + counts[neuron]] = pos
        counts[neuron] += 1
    return counts, positions


def encode_spikes_payload(case):
    n, w = case["n_neurons"], case["window"]
    counts, positions = spike_arrays(n, w, case["spikes"])
    buf = bytearray(600)
    end = spikes.encode_into(
        buf, 0, case["t0"], counts, positions, w, w, n, case["first"], case["count"]
    )
    return bytes(buf[:end])


# --- checks --------------------------------------------------------------------------------


def check_crc16(case):
    return crc16(unhexlify(case["data"])) == case["crc"]


def check_cobs(case):
    data = unhexlify(case["data"])
    out = bytearray(cobs.encoded_size_max(len(data)))
    end = cobs.encode_into(data, len(data), out)
    if hexstr(out[:end]) != case["encoded"]:
        return False
    enc = unhexlify(case["encoded"])
    back = bytearray(len(enc))
    size = cobs.decode_into(enc, 0, len(enc), back)
    return hexstr(back[:size]) == case["data"]


def check_spikes(case):
    payload = encode_spikes_payload(case)
    if hexstr(payload) != case["payload"]:
        return False
    neurons, offsets = [], []
    t0 = spikes.decode(
        payload, 0, len(payload), case["n_neurons"], case["window"], neurons, offsets
    )
    decoded = [[a, b] for a, b in zip(neurons, offsets)]
    return t0 == case["t0"] & 0xFFFF and decoded == [list(s) for s in case["spikes"]]


def check_frame(case):
    frame_type = case["type"]
    payload = unhexlify(case["payload"])
    if "fields" in case and message_from_fields(frame_type, case["fields"]) != payload:
        return False
    if frames.build(frame_type, case["seq"], payload) != unhexlify(case["wire"]):
        return False
    got = []

    def handler(t, seq, body, n):
        got.append((t, seq, bytes(body[HEADER_SIZE : HEADER_SIZE + n])))

    FrameReader(handler).feed(unhexlify(case["wire"]))
    if got != [(frame_type, case["seq"], payload)]:
        return False
    return "fields" not in case or fields_of(frame_type, payload) == case["fields"]


class _Spikes:
    def __init__(self):
        self.spikes = []

    def on_spikes(self, session_index, window_tick, neurons, ticks):
        for neuron, tick in zip(neurons, ticks):
            self.spikes.append([session_index, neuron, tick])


def decode_stream(wire, chunk):
    listener = _Spikes()
    decoder = SessionDecoder(listener)
    reader = FrameReader(decoder.frame)
    for i in range(0, len(wire), chunk):
        reader.feed(wire[i : i + chunk])
    counters = reader.counters()
    counters.update(decoder.counters())
    return counters, listener.spikes


def check_stream(case):
    wire = unhexlify(case["wire"])
    for chunk in (1, 7, 64, len(wire) or 1):
        counters, got = decode_stream(wire, chunk)
        if got != case["spikes"]:
            return False
        for key in case["counters"]:
            if counters[key] != case["counters"][key]:
                return False
    return True


CHECKS = {
    "crc16": check_crc16,
    "cobs": check_cobs,
    "spikes": check_spikes,
    "frames": check_frame,
    "streams": check_stream,
}


def load(vector_dir, name):
    with open(vector_dir + "/" + name + ".json") as f:
        return json.load(f)


def run_all(vector_dir):
    """Return (passed, failed names)."""
    passed = 0
    failed = []
    for name in VECTOR_FILES:
        for case in load(vector_dir, name)["cases"]:
            try:
                ok = CHECKS[name](case)
            except Exception as error:  # a crash is a failure of that vector, not of the run
                ok = False
                case = dict(case, name=case.get("name", "?") + " (%r)" % error)
            if ok:
                passed += 1
            else:
                failed.append(name + ": " + case.get("name", "?"))
    return passed, failed


if __name__ == "__main__":
    passed, failed = run_all(sys.argv[1])
    for name in failed:
        print("FAILED", name)
    print("%d passed, %d failed" % (passed, len(failed)))
    sys.exit(1 if failed else 0)
