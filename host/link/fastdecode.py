"""Bulk log decoding in C (neurohand._fastdecode), for logs and high rates.

Gives exactly the spikes and counters of the portable decoder (shared_protocol.session),
tens of times faster; tests hold the two to that.
"""

import numpy as np

from .._fastdecode import ffi, lib

_COUNTER_NAMES = (
    "frames_ok",
    "crc_errors",
    "cobs_errors",
    "short_frames",
    "oversize_frames",
    "version_errors",
    "resyncs",
    "bytes_discarded",
    "pending_bytes",
    "sessions",
    "sequence_gaps",
    "frames_lost",
    "malformed",
    "unknown_types",
    "spike_frames_without_session",
    "spikes",
)
_TYPE_NAMES = ("hello", "spikes", "raw", "status", "command", "ack", "session")


def decode_log(data):
    """Decode a whole byte log. Returns (counters, session, neuron, tick, hello_runs):
    counters as in the portable decoder; int32/int32/int64 arrays, one entry per spike;
    and for each session the (start, end) offsets in data of the run holding the HELLO that
    gave it its layout, then those of the run holding the SESSION frame that opened it
    (-1, -1 when the HELLO did)."""
    data = bytes(data)
    capacity = max(1024, 16 * len(data))
    hello_capacity = 16
    counters = ffi.new("nh_counters *")
    while True:
        session = np.empty(capacity, np.int32)
        neuron = np.empty(capacity, np.int32)
        tick = np.empty(capacity, np.int64)
        runs = np.empty(4 * hello_capacity, np.int64)
        n = lib.nh_decode_log(
            data,
            len(data),
            ffi.from_buffer("int32_t[]", session),
            ffi.from_buffer("int32_t[]", neuron),
            ffi.from_buffer("int64_t[]", tick),
            capacity,
            ffi.from_buffer("int64_t[]", runs),
            hello_capacity,
            counters,
        )
        if n == -1:
            capacity *= 4
        elif n == -2:
            hello_capacity *= 4
        else:
            break
    out = {name: int(getattr(counters, name)) for name in _COUNTER_NAMES}
    for index, name in enumerate(_TYPE_NAMES):
        out[name + "_frames"] = int(counters.by_type[index])
    hello_runs = runs[: 4 * out["sessions"]].reshape(-1, 4)
    return out, session[:n].copy(), neuron[:n].copy(), tick[:n].copy(), hello_runs
