"""Live pipeline benchmark: what the host spends, on one core, to keep up with the whole hand
while a spiking classifier decides.

Workload: the synthetic grasp of the encoder benchmark (bench/encoders.py: 4 fingertips at
333 Hz, 7 event-driven skin cells) plus the ESP32's 10 spindle afferents as Poisson trains
(100 Hz each, as the device would send them), processed as a live host does every `--chunk-ms`
of sensor time: push the new samples, run the receptor encoder to the chunk's end, bin every
spike for the model, update the trial segmenter with the grip, and step the SNN (the paper's
network, 97 inputs, 37 classes, 40 ms bins) over the bins that completed. torch and the
encoder each get one thread.

    realtime_fraction      wall time of the whole loop / sensor time (the goal: <= 0.10)
    snn_fraction           the SNN's part of it
    decision_latency_ms    per completed bin, the wall time from the moment its last sample
                           is in to the updated decision: median and max (the host's share of
                           the latency; the release itself is detected after the segmenter's
                           hold time, segmenter.py)
"""

import time

import numpy as np

from ..encoders.hand import HandEncoder
from ..encoders.trial import input_neurons
from ..layout import Layout, select
from ..live.binner import Binner
from ..live.segmenter import Segmenter
from .encoders import chunk_streams, grasp_streams

NAME = "live"
HELP = "the live host loop (encoders, binning, segmenter, streaming SNN) against real time"

SPINDLE_RATE_HZ = 100.0


def add_arguments(parser):
    parser.add_argument("--seconds", type=float, default=30.0, help="sensor time (30 s)")
    parser.add_argument("--chunk-ms", type=float, default=20.0, help="update period (20 ms)")
    parser.add_argument("--bin-ms", type=float, default=40.0)
    parser.add_argument("--seed", type=int, default=2026)


class _Network:
    def __init__(self, network):
        self.network_ = network


def run(args):
    import torch  # here: `neurohand bench` and its other benchmarks start without it

    if not (args.seconds > 0 and args.chunk_ms > 0 and args.bin_ms > 0):
        raise ValueError("--seconds, --chunk-ms and --bin-ms must be > 0")
    if args.seconds * 1000 < args.bin_ms:
        raise ValueError("--seconds must hold at least one bin (%g ms)" % args.bin_ms)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _run(args)
    finally:
        torch.set_num_threads(threads)


def _run(args):
    import torch

    from ..live.decision import LiveClassifier
    from ..snn import SpikingClassifier

    layout = Layout()
    streams = grasp_streams(args.seconds, args.seed, layout)
    rng = np.random.default_rng(args.seed)
    n_spindle = 10
    count = rng.poisson(SPINDLE_RATE_HZ * args.seconds, n_spindle)
    spindle_neuron = np.repeat(np.arange(n_spindle), count)
    spindle_time = rng.uniform(0, args.seconds, count.sum())
    order = np.argsort(spindle_time)
    spindle_neuron, spindle_time = spindle_neuron[order], spindle_time[order]

    names, groups = input_neurons(layout)
    channels = [names[k] for k in select(groups, "all")]
    torch.manual_seed(args.seed)
    network = SpikingClassifier(len(channels), 37).eval()
    model = {"model": "snn", "classes": ["class%d" % k for k in range(37)],
             "inputs": {"channels": channels, "bin_ms": args.bin_ms}}  # fmt: skip
    live = LiveClassifier(model, _Network(network))
    encoder = HandEncoder(layout)
    binner = Binner(channels, args.bin_ms)
    binner.register("host", layout.neuron_names())
    binner.register("esp32", names[layout.n_neurons :])
    segmenter = Segmenter()
    chunks = chunk_streams(streams, args.seconds, args.chunk_ms / 1000.0)
    normal = [3 * k + 2 for k in range(len(layout.fingertips))]

    latencies, snn_s = [], 0.0
    spindle_at = 0
    start = time.perf_counter()
    for end, chunk in chunks:
        t_in = time.perf_counter()
        for source, (times, values) in chunk.items():
            encoder.push(source, times, values)
        spikes = encoder.run_until(end)
        binner.add("host", spikes.neuron, spikes.time_s)
        stop = np.searchsorted(spindle_time, end)
        binner.add("esp32", spindle_neuron[spindle_at:stop], spindle_time[spindle_at:stop])
        spindle_at = stop
        times, values = chunk["fingertip"]
        if len(times):
            segmenter.update(times[-1], float(np.abs(values[-1, normal]).sum()))
        bins = binner.take(end)
        if bins.shape[1]:
            t_snn = time.perf_counter()
            live.feed(bins)
            live.decision()
            done = time.perf_counter()
            snn_s += done - t_snn
            latencies.append(done - t_in)
    wall = time.perf_counter() - start
    return {
        "workload": "paper's hand (101 host neurons + 10 spindle afferents), %.0f s, "
        "updates every %g ms, SNN %d inputs -> 37 classes, %g ms bins, one thread"
        % (args.seconds, args.chunk_ms, len(channels), args.bin_ms),
        "realtime_fraction": round(wall / args.seconds, 4),
        "snn_fraction": round(snn_s / args.seconds, 4),
        "snn_ms_per_bin": round(1000 * snn_s / max(1, live.bins), 3),
        "decision_latency_ms": {
            "median": round(1000 * float(np.median(latencies)), 3),
            "max": round(1000 * float(np.max(latencies)), 3),
        },
        "bins": live.bins,
        "late_spikes": binner.late_spikes,
    }
