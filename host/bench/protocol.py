"""Spike protocol benchmark on the reference workload.

Workload: 10 neurons (5 stretch sensors x Ia, II), independent Poisson spike trains at 1 ms
ticks (one Bernoulli draw per neuron and tick, p = rate x tick), each neuron's rate drawn
uniformly from 20-300 Hz, 60 s, fixed seed. Reports the wire cost of the SPIKES frames with
everything included (header, CRC, COBS, delimiter) against the information bound h(p)/(8p) of
the workload's own rates, the speed of both host decoders (checked to agree), and the cost of
the firmware's encoding path in the MicroPython unix port (checked to produce the same bytes).
"""

import json
import math
import os
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from shared_protocol.constants import DEFAULT_TICK_US, DEFAULT_WINDOW_TICKS, SENSOR_BENDLABS_1AXIS
from shared_protocol.messages import Hello, Session, Status
from shared_protocol.sender import FrameSender, SpikeWindow

from ..board import micropython_port
from ..link.spikelog import read_log

NAME = "protocol"
HELP = "bytes per spike, decoder speed, MicroPython encoder cost"

_MICROPYTHON_SCRIPT = Path(__file__).with_name("micropython_encode.py")


def add_arguments(parser):
    parser.add_argument("--seed", type=int, default=2026, help="workload seed (default 2026)")
    parser.add_argument(
        "--duration", type=float, default=60.0, help="seconds of spikes (default 60)"
    )


def reference_workload(
    seed=2026, duration_s=60.0, n_neurons=10, rate_hz=(20.0, 300.0), tick_us=DEFAULT_TICK_US
):
    """(rates in Hz, raster: bool array of ticks x neurons)."""
    rng = np.random.default_rng(seed)
    rates = rng.uniform(rate_hz[0], rate_hz[1], n_neurons)
    n_ticks = int(round(duration_s * 1e6 / tick_us))
    raster = rng.random((n_ticks, n_neurons)) < rates * tick_us * 1e-6
    return rates, raster


def entropy_bytes_per_spike(rates, tick_us):
    """Information bound: sum of h(p) over neurons per tick, over expected spikes per tick."""
    p = np.asarray(rates) * tick_us * 1e-6
    h = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
    return float(h.sum() / (8 * p.sum()))


def stretch_hello(n_sensors, tick_us, window, session=1):
    """HELLO of a device with n_sensors one-axis stretch sensors, each with an Ia and a II."""
    sensors = [(SENSOR_BENDLABS_1AXIS, i, "stretch%d" % i) for i in range(n_sensors)]
    neurons = [(i, afferent) for i in range(n_sensors) for afferent in (0, 1)]
    return Hello(session, 0, tick_us, window, (0, 1, 0), 150000, b"bench", sensors, neurons, [])


def windows_of(raster, window):
    """Per window, a list of (tick offset, neuron) in time order."""
    n_windows = raster.shape[0] // window
    blocks = raster[: n_windows * window].reshape(n_windows, window, raster.shape[1])
    w, t, i = np.nonzero(blocks)
    bounds = np.searchsorted(w, np.arange(n_windows + 1))
    t, i = t.tolist(), i.tolist()
    return [list(zip(t[a:b], i[a:b])) for a, b in zip(bounds[:-1], bounds[1:])]


def encode_log(windows, n_neurons, tick_us, window, status_every_s=None, hello=True):
    """Encode with the shared sender. Returns (log bytes, bytes of SPIKES frames alone)."""
    log = bytearray()
    sender = FrameSender(lambda buf, n: log.extend(buf[:n]))
    spike_window = SpikeWindow(n_neurons, window)
    if hello:
        sender.send_hello(stretch_hello(n_neurons // 2, tick_us, window))
    spike_bytes = 0
    per_status = int(status_every_s * 1e6 / (tick_us * window)) if status_every_s else 0
    for index, spikes in enumerate(windows):
        spike_window.clear()
        for offset, neuron in spikes:
            spike_window.add(neuron, offset)
        spike_bytes += sender.send_spikes(index * window, spike_window)
        if per_status and (index + 1) % per_status == 0:
            now = (index + 1) * window
            sender.send_status(
                Status([(0, 0)] * (n_neurons // 2), now_ticks=now, frames=sender.frames_sent)
            )
            if hello:  # the firmware sends its SESSION frame with every STATUS
                sender.send_session(Session(1, now, tick_us, window, n_neurons, 150000, 0))
    return bytes(log), spike_bytes


def _best_time(fn, repeats, min_total_s=0.0):
    best = math.inf
    start = time.perf_counter()
    runs = 0
    while runs < repeats or time.perf_counter() - start < min_total_s:
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
        runs += 1
    return best


def _workload_file(windows, n_neurons, window, path):
    out = bytearray(struct.pack("<HHI", n_neurons, window, len(windows)))
    for spikes in windows:
        counts = [0] * n_neurons
        per_neuron = [[] for _ in range(n_neurons)]
        for offset, neuron in spikes:
            counts[neuron] += 1
            per_neuron[neuron].append(offset)
        out += bytes(counts)
        for offsets in per_neuron:
            out += bytes(offsets)
    Path(path).write_bytes(out)


def micropython_encode(windows, n_neurons, window, expected_spike_log):
    """Time the encoding path in the MicroPython unix port; check its bytes match CPython's."""
    with tempfile.TemporaryDirectory() as tmp:
        workload = os.path.join(tmp, "workload.bin")
        out = os.path.join(tmp, "frames.bin")
        _workload_file(windows, n_neurons, window, workload)
        try:
            proc = micropython_port.run_script(_MICROPYTHON_SCRIPT, workload, out)
        except FileNotFoundError as error:
            return {"error": str(error)}
        if proc.returncode != 0:
            return {"error": "micropython failed: " + (proc.stderr or proc.stdout).strip()[-500:]}
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        result["identical_bytes"] = Path(out).read_bytes() == expected_spike_log
    return result


def run(args):
    tick_us = DEFAULT_TICK_US
    window = DEFAULT_WINDOW_TICKS
    rates, raster = reference_workload(args.seed, args.duration, tick_us=tick_us)
    n_neurons = raster.shape[1]
    windows = windows_of(raster, window)
    n_spikes = int(raster[: len(windows) * window].sum())

    t = time.perf_counter()
    log, spike_bytes = encode_log(windows, n_neurons, tick_us, window)
    cpython_encode_s = time.perf_counter() - t
    hello_bytes = len(log) - spike_bytes
    control_log, _ = encode_log(windows, n_neurons, tick_us, window, status_every_s=1.0)

    fast = read_log(log, "fast")
    portable = read_log(log, "portable")
    agree = (
        fast.counters == portable.counters
        and np.array_equal(fast.neuron, portable.neuron)
        and np.array_equal(fast.tick, portable.tick)
    )
    truth_t, truth_i = np.nonzero(raster[: len(windows) * window])
    order = np.lexsort((truth_t, truth_i, truth_t // window))
    lossless = np.array_equal(fast.neuron, truth_i[order]) and np.array_equal(
        fast.tick, truth_t[order]
    )

    fast_s = _best_time(lambda: read_log(log, "fast"), repeats=5, min_total_s=1.0)
    portable_s = _best_time(lambda: read_log(log, "portable"), repeats=1)

    bound = entropy_bytes_per_spike(rates, tick_us)
    bytes_per_spike = spike_bytes / n_spikes
    spikes_only, _ = encode_log(windows, n_neurons, tick_us, window, hello=False)
    mp = micropython_encode(windows, n_neurons, window, spikes_only)
    return {
        "workload": "%d neurons, rates U(20,300) Hz, %.0f s, tick %d us, seed %d"
        % (n_neurons, args.duration, tick_us, args.seed),
        "spikes": n_spikes,
        "frames": len(windows),
        "frame_ms": window * tick_us / 1000.0,
        "bytes_per_spike": round(bytes_per_spike, 4),
        "bytes_per_spike_with_control": round((len(control_log) - hello_bytes) / n_spikes, 4),
        "entropy_bytes_per_spike": round(bound, 4),
        "ratio_to_bound": round(bytes_per_spike / bound, 4),
        "bytes_per_frame_mean": round(spike_bytes / len(windows), 2),
        "decode_lossless": bool(lossless),
        "decoders_agree": bool(agree),
        "decode_spikes_per_s_fast": round(n_spikes / fast_s),
        "decode_spikes_per_s_portable": round(n_spikes / portable_s),
        "fast_speedup_vs_portable": round(portable_s / fast_s, 1),
        "cpython_encode_us_per_frame": round(cpython_encode_s * 1e6 / len(windows), 1),
        "micropython_encode_us_per_frame": (
            round(mp["us_per_frame"], 1) if "us_per_frame" in mp else None
        ),
        "micropython_heap_bytes_per_frame": (
            round(mp["heap_bytes_allocated"] / mp["frames"], 3) if "frames" in mp else None
        ),
        "micropython_identical_bytes": mp.get("identical_bytes"),
        **({"micropython_error": mp["error"]} if "error" in mp else {}),
    }
