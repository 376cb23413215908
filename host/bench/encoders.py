"""Encoder benchmark: the C receptor kernel against the numpy reference, side by side.

Workload: the paper's hand (101 host-side neurons: 4 fingertips x 3 axes x SA+RA, 7 skin
cells x (3 forces x SA+RA, 3 accelerations RA, 2 thermoreceptors)) through a synthetic
grasp: fingertip forces rising to 6 N and back over the trial at 333 Hz with 0.01 N noise,
each skin cell sending event-driven updates (40 % of its 250 Hz samples) of a press, vibration
noise and a warming contact. Both implementations get the same held input currents
(1 ms steps); the C figure is also given for a large population, where per-step overhead
vanishes. The full-hand real-time factor runs the streaming encoder (samples pushed per
source, then run_until) with chunks of the given length: simulated seconds per wall second.
`full_hand_us_per_simulated_s` splits the headline figure (1 s chunks) into the time in push
and in run_until, per simulated second.
"""

import time

import numpy as np

from ..encoders import izhikevich
from ..encoders.hand import HandEncoder, encode_trial
from ..layout import Layout

NAME = "encoders"
HELP = "receptor neurons: C extension vs numpy reference, and the full hand streaming"


def add_arguments(parser):
    parser.add_argument("--seconds", type=float, default=10.0, help="trial length (10 s)")
    parser.add_argument("--seed", type=int, default=2026)


def grasp_streams(duration_s, seed, layout=None):
    """{source: (times_s, values)} of the synthetic grasp described in the module docstring."""
    layout = layout if layout is not None else Layout()
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration_s, 1 / 333.0)
    grip = 6.0 * np.sin(np.pi * t / duration_s)[:, None]
    n_tip = 3 * len(layout.fingertips)
    streams = {"fingertip": (t, grip + 0.01 * rng.standard_normal((len(t), n_tip)))}
    for cell in layout.skin_cell_ids:
        grid = np.arange(0, duration_s, 1 / 250.0)  # the cell samples at 250 Hz and sends
        tc = grid[rng.random(len(grid)) < 0.4]  # when a value changed enough: 40 % here
        press = np.clip(3 * np.sin(np.pi * tc / duration_s + cell), 0, None)[:, None]
        accel = 0.2 * rng.standard_normal((len(tc), 3))
        temperature = 30.0 + 2.0 * press.repeat(2, 1)
        streams["cell%d" % cell] = (tc, np.column_stack([press.repeat(3, 1), accel, temperature]))
    return streams


def held_currents(encoder, streams, duration_s):
    """(steps, neurons) float32 currents of the encoder's neurons, each sample held from the
    first step at or after it (what the streaming encoder feeds its kernel)."""
    n_steps = int(round(duration_s * 1000 / encoder.dt_ms))
    out = np.zeros((n_steps, encoder.layout.n_neurons), dtype=np.float32)
    for source, (times, values) in streams.items():
        src = encoder.sources[source]
        sample_currents = src.currents(times, np.asarray(values, dtype=np.float64))
        first_step = np.ceil((times - encoder.t0_s) * 1000 / encoder.dt_ms - 1e-9)
        index = np.searchsorted(first_step, np.arange(n_steps), side="right") - 1
        block = np.where((index >= 0)[:, None], sample_currents[np.maximum(index, 0)], 0)
        out[:, src.first_neuron : src.first_neuron + src.n_neurons] = block
    return out


def _best(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def chunk_streams(streams, duration_s, chunk_s):
    """[(end, {source: (times, values)})]: the recording cut into chunks of chunk_s, as a
    live host receives it (done before a benchmark's clock starts)."""
    edges = np.append(np.arange(0, duration_s, chunk_s), duration_s)
    slices = []
    for start, end in zip(edges[:-1], edges[1:]):
        chunk = {}
        for source, (times, values) in streams.items():
            m = (times >= start) & (times < end)
            chunk[source] = (times[m], values[m])
        slices.append((end, chunk))
    return slices


def _stream(streams, duration_s, chunk_s):
    """(wall s, [Spikes per chunk], s in push, s in run_until) of one streaming pass."""
    encoder = HandEncoder()
    slices = chunk_streams(streams, duration_s, chunk_s)
    clock = time.perf_counter
    out, pushing, running = [], 0.0, 0.0
    start = clock()
    for end, chunk in slices:
        t0 = clock()
        for source, (times, values) in chunk.items():
            encoder.push(source, times, values)
        t1 = clock()
        out.append(encoder.run_until(end))
        pushing += t1 - t0
        running += clock() - t1
    return clock() - start, out, pushing, running


def run(args):
    layout = Layout()
    streams = grasp_streams(args.seconds, args.seed, layout)
    encoder = HandEncoder(layout)
    currents = held_currents(encoder, streams, args.seconds)
    params = encoder.population_params()
    n_steps, n = currents.shape

    c_s, c_spikes = _best(lambda: izhikevich.simulate(currents, params), 5)
    ref_steps = min(n_steps, 2000)  # the reference is slow; the same first 2 s for both
    ref_s, ref_spikes = _best(
        lambda: izhikevich.simulate_reference(currents[:ref_steps], params), 2
    )
    c_short_s, c_short = _best(lambda: izhikevich.simulate(currents[:ref_steps], params), 5)
    big = np.random.default_rng(1).uniform(0, 25, (1000, 10_000)).astype(np.float32)
    big_s, _ = _best(lambda: izhikevich.simulate(big, izhikevich.SA), 3)

    batch = encode_trial(streams, args.seconds, layout)
    factors = {}
    identical = True
    for chunk_ms in (20, 100, 1000, int(args.seconds * 1000)):
        wall, parts, pushing, running = min(
            (_stream(streams, args.seconds, chunk_ms / 1000) for _ in range(3)),
            key=lambda r: r[0],
        )
        factors[str(chunk_ms)] = round(args.seconds / wall)
        if chunk_ms == 1000:  # where the headline's time goes
            split = {"push": pushing, "run_until": running}
            split = {k: round(v / args.seconds * 1e6, 1) for k, v in split.items()}
        identical &= np.array_equal(np.concatenate([p.neuron for p in parts]), batch.neuron)
        identical &= np.array_equal(np.concatenate([p.step for p in parts]), batch.step)

    updates = n * n_steps
    return {
        "workload": "paper's hand, %d neurons, synthetic grasp %.0f s, 1 ms steps, seed %d"
        % (n, args.seconds, args.seed),
        "spikes_per_s": round(len(c_spikes[0]) / args.seconds),
        "c_neuron_updates_per_s": round(updates / c_s),
        "numpy_neuron_updates_per_s": round(n * ref_steps / ref_s),
        "speedup": round(ref_s / c_short_s, 1),
        "c_neuron_updates_per_s_10000_neurons": round(big.size / big_s),
        "c_equals_numpy": bool(
            np.array_equal(c_short[0], ref_spikes[0]) and np.array_equal(c_short[1], ref_spikes[1])
        ),
        "realtime_factor_full_hand": factors["1000"],
        "full_hand_us_per_simulated_s": split,
        "realtime_factor_by_chunk_ms": factors,
        "streaming_equals_batch": bool(identical),
        "kernel_only_realtime_factor": round(args.seconds / c_s),
    }
