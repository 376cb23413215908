"""A decoded serial log: spikes as arrays, the sessions' HELLOs, and the damage counters.

`read_log` decodes with the C fast path (default) or the portable shared_protocol decoder;
both give identical results.
"""

from dataclasses import dataclass

import numpy as np

from shared_protocol import cobs
from shared_protocol import session as portable
from shared_protocol.constants import AFFERENT_NAMES, CRC_SIZE, HEADER_SIZE
from shared_protocol.messages import Hello, hello_from_session, unpack_hello, unpack_session

SPIKES_NPZ_FORMAT = "neurohand-spikes-1"


@dataclass
class SpikeLog:
    counters: dict
    session: np.ndarray  # int32: index of the session (HELLO) each spike belongs to
    neuron: np.ndarray  # int32: neuron id in that session's address map
    tick: np.ndarray  # int64: device tick, session-relative, unwrapped
    hellos: list  # Hello of each session

    def time_s(self):
        """Spike times in seconds of device time."""
        tick_us = np.array([h.tick_us for h in self.hellos] or [0], dtype=np.float64)
        return self.tick * tick_us[self.session] * 1e-6

    def spikes_per_neuron(self):
        rows = []
        for index, hello in enumerate(self.hellos):
            counts = np.bincount(self.neuron[self.session == index], minlength=hello.n_neurons)
            for neuron, (sensor, afferent) in enumerate(hello.neurons):
                rows.append(
                    {
                        "session": index,
                        "neuron": neuron,
                        "sensor": hello.sensors[sensor][2],
                        "afferent": _afferent_name(afferent),
                        "spikes": int(counts[neuron]),
                    }
                )
        return rows

    def summary(self):
        out = dict(self.counters)
        out["sessions_info"] = [_hello_info(h) for h in self.hellos]
        out["spikes_per_neuron"] = self.spikes_per_neuron()
        return out

    def save_npz(self, path):
        """Write the spikes as .npz: session, neuron, tick, time_s arrays, the tick length of
        each session (tick_us), and a format tag."""
        with open(path, "wb") as f:
            np.savez_compressed(
                f,
                format=np.array(SPIKES_NPZ_FORMAT),
                session=self.session,
                neuron=self.neuron,
                tick=self.tick,
                time_s=self.time_s(),
                tick_us=np.array([h.tick_us for h in self.hellos], dtype=np.int64),
            )


def _afferent_name(code):
    return AFFERENT_NAMES[code] if code < len(AFFERENT_NAMES) else "afferent%d" % code


def _hello_info(hello: Hello):
    return {
        "session_id": hello.session,
        "device_id": hello.device_id.hex(),
        "firmware": "%d.%d.%d" % hello.firmware,
        "protocol_minor": hello.protocol_minor,
        "tick_us": hello.tick_us,
        "window_ticks": hello.window_ticks,
        "sample_rate_hz": hello.sample_rate_mhz / 1000.0,
        "n_neurons": hello.n_neurons,
        "sensors": [name for _, _, name in hello.sensors],
    }


def _payload(data, start, end):
    body = bytearray(end - start)
    size = cobs.decode_into(data, start, end, body)
    return body, size - CRC_SIZE


def _hello_from_runs(data, runs):
    """The Hello of a session from the fast decoder's runs: its HELLO's, or the HELLO's
    layout with the parameters of the SESSION frame that opened it."""
    body, end = _payload(data, int(runs[0]), int(runs[1]))
    hello = unpack_hello(body, HEADER_SIZE, end)
    if runs[2] < 0:
        return hello
    body, end = _payload(data, int(runs[2]), int(runs[3]))
    return hello_from_session(hello, unpack_session(body, HEADER_SIZE, end))


def read_log(data, decoder="fast"):
    """Decode a captured byte log (bytes) into a SpikeLog. decoder: "fast" or "portable"."""
    if decoder == "fast":
        from .fastdecode import decode_log

        counters, session, neuron, tick, runs = decode_log(data)
        hellos = [_hello_from_runs(data, r) for r in runs]
        return SpikeLog(counters, session, neuron, tick, hellos)
    if decoder == "portable":
        counters, session, neuron, tick, hellos = portable.decode_log(data)
        return SpikeLog(
            counters,
            np.asarray(session, dtype=np.int32),
            np.asarray(neuron, dtype=np.int32),
            np.asarray(tick, dtype=np.int64),
            hellos,
        )
    raise ValueError("decoder must be 'fast' or 'portable'")
