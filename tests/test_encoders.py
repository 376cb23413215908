"""Receptor encoders: the C extension against the numpy reference (same spikes, bit for
bit), the dynamics the paper relies on, the documented gains, streaming against batch, and
the differentiator neuron."""

import math
from array import array

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from neurohand.encoders import currents, izhikevich, spindle
from neurohand.encoders.differentiator import (
    Differentiator,
    differentiate,
    differentiate_reference,
    steady_state,
)
from neurohand.encoders.exp64 import exp64
from neurohand.encoders.hand import HandEncoder, encode_trial
from neurohand.encoders.izhikevich import RA, SA, Population, simulate, simulate_reference
from neurohand.encoders.spindle import DEFAULT_PARAMS, TICK_US, encode_stretch
from neurohand.layout import Layout


def _same(a, b):
    return np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@pytest.mark.parametrize("dt_ms", [1.0, 0.5, 0.25, 0.3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_c_and_reference_give_the_same_spikes(dt_ms, seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    params = [SA if k else RA for k in rng.integers(0, 2, n)]
    # Held steps of random height, some beyond the useful range, some negative.
    levels = rng.uniform(-5, 60, (int(rng.integers(1, 30)), n)).astype(np.float32)
    currents_ = np.repeat(levels, rng.integers(1, 80, len(levels)), axis=0)
    c_spikes = simulate(currents_, params, dt_ms)
    ref_spikes = simulate_reference(currents_, params, dt_ms)
    assert len(c_spikes[0]) > 0
    assert _same(c_spikes, ref_spikes)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(1, 300), min_size=1, max_size=6), st.integers(0, 2**31))
def test_state_carries_across_calls(cuts, seed):
    rng = np.random.default_rng(seed)
    currents_ = rng.uniform(0, 40, (sum(cuts), 13)).astype(np.float32)
    whole = simulate(currents_, SA)
    pop = Population([SA] * 13)
    parts, at = [], 0
    for cut in cuts:
        steps, neurons = simulate(currents_[at : at + cut], SA, population=pop)
        parts.append((steps + at, neurons))
        at += cut
    assert _same(whole, tuple(np.concatenate(x) for x in zip(*parts)))


def test_kernel_survives_more_spikes_than_its_buffer():
    # Every neuron fires often for a long run: the spike buffer refills many times.
    currents_ = np.full((20_000, 300), 200.0, dtype=np.float32)
    steps, neurons = simulate(currents_, RA)
    ref = simulate_reference(currents_[:2000], RA)
    assert len(steps) > 1_000_000
    assert _same((steps[steps < 2000], neurons[steps < 2000]), ref)
    assert np.all(np.diff(steps) >= 0)


def _rate(params, current, seconds=1.0):
    steps, _ = simulate(np.full((int(seconds * 1000), 1), current, np.float32), params)
    return len(steps), steps


def test_neurons_rest_without_input():
    for params in (SA, RA):
        v, u = params.resting_state()
        assert 0.04 * v * v + 5 * v + 140 - u == pytest.approx(0, abs=1e-9)
        assert _rate(params, 0.0)[0] == 0


def test_sa_rheobase():
    # A regular-spiking Izhikevich neuron starts to fire repetitively near 3.8 mV/ms.
    assert izhikevich.SA_RHEOBASE == 3.8
    assert _rate(SA, 3.7, 2.0)[0] <= 1  # at most the onset transient
    assert _rate(SA, 3.9, 2.0)[0] >= 5


def test_sa_fires_regularly_under_a_step():
    count, steps = _rate(SA, 20.0, 3.0)
    isi = np.diff(steps)
    assert isi[0] < isi[5:].mean()  # the first interval is short: spike-frequency adaptation
    # Then a steady rate: on the 1 ms grid the intervals fall on neighbouring whole
    # milliseconds, so they vary a little, but they do not drift.
    late = isi[steps[1:] >= 500]
    assert late.std() / late.mean() < 0.15
    first, second = np.sum((steps >= 500) & (steps < 1750)), np.sum(steps >= 1750)
    assert abs(first - second) <= 2


def test_ra_is_silent_under_a_constant_signal_and_answers_its_changes():
    enc = HandEncoder()
    t = np.arange(0, 2, 1 / 333)
    force = np.full((len(t), 12), 4.0)
    force[t >= 1.5, 0] = np.linspace(4, 14, (t >= 1.5).sum())  # thumb Fx ramps up at 1.5 s
    enc.push("fingertip", t, force)
    spikes = enc.run_until(2.0)
    names = enc.layout.neuron_names()
    ra = spikes.neuron[[names[k].endswith(".RA") for k in spikes.neuron]]
    ra_times = spikes.time_s[[names[k].endswith(".RA") for k in spikes.neuron]]
    # RA neurons fire at the onset (the first sample's step up from nothing is no change:
    # 0) and when the force changes; under the constant 4 N, none fires.
    assert not np.any((ra_times > 0.2) & (ra_times < 1.5))
    assert set(ra[ra_times >= 1.5]) == {names.index("thumb.Fx.RA")}
    sa = spikes.neuron[[names[k].endswith(".SA") for k in spikes.neuron]]
    assert len(set(sa)) == 12  # every SA codes its 4 N


def test_thermoreceptor_bursts_at_the_activation_temperature():
    current = float(currents.thermo_current(currents.T_A_C))
    assert current == pytest.approx(20 * np.exp(-0.5))
    count, steps = _rate(RA, current)
    isi = np.diff(steps)
    assert isi[0] <= 5 and isi[1] <= 5  # a burst at the step
    assert isi[2:].mean() > 4 * isi[:2].mean()  # then spaced firing
    assert currents.thermo_current(60.0) == currents.I_MAX  # fully on above T_max
    low = float(currents.thermo_current(25.0))
    assert 0 < low < current and _rate(RA, low)[0] > 5  # ongoing activity when cool


DOCUMENTED_RATES = [  # (neuron, gain x input, spikes in 1 s): the table in currents.py
    (SA, 12 * 0.25, 1), (SA, 12 * 0.5, 13), (SA, 12 * 1.0, 25), (SA, 12 * 2.0, 47),
    (SA, 12 * 4.0, 87),
    (RA, 0.1 * 5, 1), (RA, 0.1 * 10, 9), (RA, 0.1 * 50, 22), (RA, 0.1 * 200, 63),
    (RA, 0.25 * 2, 1), (RA, 0.25 * 10, 14), (RA, 0.25 * 50, 43), (RA, 0.25 * 200, 204),
    (RA, 0.1 * 2.5, 0), (RA, 0.1 * 25, 14), (RA, 0.1 * 100, 33), (RA, 0.1 * 500, 204),
    (RA, float(currents.thermo_current(25.0)), 17), (RA, float(currents.thermo_current(32.0)), 28),
    (RA, float(currents.thermo_current(38.0)), 42), (RA, 20.0, 63),
]  # fmt: skip


@pytest.mark.parametrize("params, current, spikes", DOCUMENTED_RATES)
def test_documented_rates(params, current, spikes):
    assert _rate(params, current)[0] == pytest.approx(spikes, abs=2)


@pytest.mark.parametrize(
    "force, spikes",
    [(0.0, 0), (0.02, 0), (0.1, 7), (0.5, 12), (1.0, 17), (2.0, 27), (4.0, 45), (8.0, 78),
     (16.0, 172)],
)  # fmt: skip
def test_documented_fingertip_sa_rates(force, spikes):
    """The fingertip SA rows of currents.py's table, through the hand encoder: the neurons
    start at rest under their bias, so a sensor at rest (or below 0.04 N) stays silent."""
    t = np.arange(0, 1, 1 / 333.0)
    values = np.zeros((len(t), 12))
    values[:, 0] = values[:, 4] = force  # thumb Fx and index Fy: both signs of shear
    values[:, 4] *= -1
    out = encode_trial({"fingertip": (t, values)}, 1.0)
    names = Layout().neuron_names()
    for name in ("thumb.Fx.SA", "index.Fy.SA"):
        assert (out.neuron == names.index(name)).sum() == pytest.approx(spikes, abs=2)


def test_skin_sa_bias_moves_its_threshold():
    t = np.arange(0, 1, 1 / 100.0)
    values = np.zeros((len(t), 8))
    values[:, 0], values[:, 6:] = 0.1, 30.0  # 0.1 N on a force sensor, skin warm
    cell = "cell%d" % Layout().skin_cell_ids[0]
    sa = Layout().neuron_names().index(cell + ".force0.SA")
    assert (encode_trial({cell: (t, values)}, 1.0).neuron == sa).sum() == 0
    biased = encode_trial({cell: (t, values)}, 1.0, gains=currents.Gains(sa_skin_bias=3.32))
    assert (biased.neuron == sa).sum() > 5


def test_neurons_start_at_rest_under_their_bias():
    v, u = SA.resting_state(3.6)
    assert 0.04 * v * v + 5 * v + 140 - u + 3.6 == pytest.approx(0, abs=1e-9)
    assert v < SA.resting_state(3.99)[0]  # the stable branch, below the saddle
    with pytest.raises(ValueError, match="no resting state"):
        SA.resting_state(4.5)
    pop = Population([SA, SA], currents=[3.6, 0.0])
    assert pop.current.tolist() == pytest.approx([3.6, 0.0])
    assert len(simulate(np.full((5000, 2), [3.6, 0.0], np.float32), SA, population=pop)[0]) == 0


def test_gains_defaults_match_the_documented_table():
    g = currents.Gains()
    assert (g.sa_fingertip_per_n, g.sa_fingertip_bias, g.sa_skin_per_n) == (5, 3.6, 12)
    assert (g.ra_fingertip_per_n_per_s, g.ra_skin_per_n_per_s, g.ra_accel_per_g_per_s) == (
        0.1, 0.25, 0.1,
    )  # fmt: skip


def _hand_streams(duration, seed):
    rng = np.random.default_rng(seed)
    layout = Layout()
    t = np.arange(0, duration, 1 / 333.0)
    grip = np.clip(6 * np.sin(np.pi * t / duration), 0, None)[:, None]
    streams = {"fingertip": (t, grip + 0.01 * rng.standard_normal((len(t), 12)))}
    for cell in layout.skin_cell_ids:  # event driven: irregular updates
        tc = np.sort(rng.uniform(0, duration, int(100 * duration)))
        press = np.clip(3 * np.sin(np.pi * tc / duration + cell), 0, None)[:, None]
        values = np.column_stack(
            [press.repeat(3, 1), 0.2 * rng.standard_normal((len(tc), 3)), 30 + press.repeat(2, 1)]
        )
        streams["cell%d" % cell] = (tc, values)
    return streams


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(0.001, 0.7), min_size=1, max_size=12), st.integers(0, 1000))
def test_streaming_gives_the_batch_spikes(chunks, seed):
    duration = 2.0
    streams = _hand_streams(duration, seed)
    batch = encode_trial(streams, duration)
    enc = HandEncoder()
    edges = np.minimum(np.cumsum([0.0] + chunks * 10), duration)
    edges = np.unique(np.append(edges, duration))
    out = []
    for start, end in zip(edges[:-1], edges[1:]):
        for source, (times, values) in streams.items():
            m = (times >= start) & (times < end)
            enc.push(source, times[m], values[m])
        out.append(enc.run_until(end))
    assert enc.late_samples == 0
    assert np.array_equal(np.concatenate([s.neuron for s in out]), batch.neuron)
    assert np.array_equal(np.concatenate([s.step for s in out]), batch.step)
    assert len(batch.neuron) > 1000


def test_late_samples_are_counted_not_lost():
    enc = HandEncoder()
    enc.run_until(0.5)
    enc.push("fingertip", [0.2, 0.6], np.full((2, 12), 3.0))  # 0.2 s is in the past
    assert enc.late_samples == 1
    spikes = enc.run_until(1.0)
    assert len(spikes.neuron) > 0 and spikes.time_s.min() >= 0.5


def test_bad_pushes_are_clear_errors():
    enc = HandEncoder()
    with pytest.raises(ValueError, match="unknown source 'cell99'"):
        enc.push("cell99", [0.0], np.zeros((1, 8)))
    with pytest.raises(ValueError, match="fingertip sends 12 values per sample, got 8"):
        enc.push("fingertip", [0.0], np.zeros((1, 8)))


def test_layout_is_the_papers_hand():
    layout = Layout()
    assert layout.n_channels == 12 + 7 * 8
    assert layout.n_neurons == 24 + 7 * 11
    names = layout.neuron_names()
    assert names[:2] == ["thumb.Fx.SA", "thumb.Fx.RA"]
    assert names[-1] == "cell7.temp1.thermo"
    assert Layout(skin_cell_ids=(10, 12)).n_neurons == 24 + 2 * 11


# -- differentiator ------------------------------------------------------------------------


def test_differentiator_c_and_reference_agree():
    rng = np.random.default_rng(4)
    for _ in range(20):
        times = np.sort(rng.uniform(0, 2000, int(rng.integers(1, 400)))).round()
        assert np.array_equal(differentiate(times), differentiate_reference(times))


def test_differentiator_silent_on_an_established_regular_train():
    # The paper's figure: a steady 200 Hz train gives no output...
    fast, slow = steady_state(5.0)
    assert fast - slow < 0
    neuron = Differentiator(v_fast=fast, v_slow=slow, t_last_ms=-5.0)
    assert len(neuron.feed(np.arange(0, 2000, 5.0))) == 0
    # ... while a train of the same length and mean rate with irregular intervals does.
    rng = np.random.default_rng(0)
    irregular = np.sort(rng.uniform(0, 2000, 400)).round()
    assert len(differentiate(irregular)) > 20


def test_differentiator_answers_a_rise_in_rate():
    slow_then_fast = np.concatenate([np.arange(0, 1000, 20.0), np.arange(1000, 1100, 4.0)])
    out = differentiate(slow_then_fast)
    assert len(out) > 0 and out.min() >= 1000  # silent at 50 Hz, fires when it speeds up
    # From rest, two inputs 5 ms apart cross the threshold (147.7 - 95.2 = 52.5 mV).
    assert list(differentiate([0.0, 5.0])) == [5.0]
    assert list(differentiate([0.0, 10.0])) == []


def test_differentiator_streaming_equals_one_call():
    rng = np.random.default_rng(5)
    times = np.sort(rng.uniform(0, 5000, 600)).round()
    neuron = Differentiator()
    parts = [neuron.feed(chunk) for chunk in np.array_split(times, 7)]
    assert np.array_equal(np.concatenate(parts), differentiate(times))
    with pytest.raises(ValueError, match="backwards"):
        neuron.feed([1.0])


def test_currents_module_is_used_by_the_hand_encoder():
    # RA's current is the magnitude of the rate of change, from the previous sample on.
    rates, last = currents.ra_current([0.0, 0.01, 0.02], np.array([[0.0], [1.0], [0.5]]), 2.0)
    assert rates[:, 0].tolist() == [0.0, 200.0, 100.0]
    assert last[0] == 0.02 and last[1].tolist() == [0.5]
    assert izhikevich.SA.c == -65 and izhikevich.RA.d == 4


# -- the C streaming core against the numpy statement --------------------------------------


def _source_samples(rng, source, n, t0=0.0):
    """n samples of a source with the awkward cases: repeated and equal times, negative,
    large, NaN and infinite values, temperatures around and above T_max."""
    times = t0 + np.cumsum(rng.choice([0.0, 0.0005, 0.003, 0.004, 0.02], n))
    width = 12 if source == "fingertip" else 8
    values = rng.normal(0, 3, (n, width))
    values[rng.random((n, width)) < 0.05] = 0.0
    values[rng.random((n, width)) < 0.01] = np.nan
    values[rng.random((n, width)) < 0.01] = np.inf
    values[rng.random((n, width)) < 0.01] = -1e300
    if source != "fingertip":
        temps = rng.choice([25.0, 38.0, 51.999, 52.0, 60.0, np.nan, -np.inf], (n, 2))
        values[:, 6:] = np.where(rng.random((n, 2)) < 0.5, temps, rng.uniform(20, 55, (n, 2)))
    return times, values


def test_thermo_current_is_the_documented_tuning_curve():
    t = np.linspace(20, 60, 1001)
    sigma = currents.T_MAX_C - currents.T_A_C
    expected = [
        20.0 if x >= 52.0 else 20.0 * exp64(-0.5 * ((52.0 - x) * (52.0 - x)) / sigma**2)
        for x in t.tolist()
    ]
    assert np.array_equal(currents.thermo_current(t), expected)
    exact = [20.0 if x >= 52.0 else 20.0 * math.exp(-0.5 * ((52 - x) / sigma) ** 2) for x in t]
    assert np.allclose(currents.thermo_current(t), exact, rtol=1e-15, atol=0)


def test_exp64_is_exp_to_one_unit_in_the_last_place():
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-700, 709, 20000), rng.uniform(-3, 0, 20000)])
    exact = np.array([math.exp(v) for v in x.tolist()])
    assert np.all(np.abs(exp64(x) - exact) <= np.spacing(exact))
    edges = exp64(np.array([np.nan, -np.inf, -701.0, 0.0, 710.0, np.inf]))
    assert np.isnan(edges[0]) and edges[1:].tolist() == [0.0, 0.0, 1.0, np.inf, np.inf]


def _reference_runs(ops, dt_ms=1.0, t0_s=0.0):
    """The spikes of a sequence of ("push", source, times, values) and ("run", t_s) by the
    numpy statement of the model: currents.py's currents in push order, each sample held
    from its step on (late samples from the encoder's next step; samples of a step in push
    order), the neurons by simulate_reference."""
    encoder = HandEncoder(dt_ms=dt_ms, t0_s=t0_s)  # its _Sources' currents only
    step, runs, events, order = 0, [], [], 0
    for op in ops:
        if op[0] == "push":
            source, times, values = op[1:]
            if not len(times):
                continue
            src = encoder.sources[source]
            steps = np.ceil((times - t0_s) * 1000.0 / dt_ms - 1e-9).astype(np.int64)
            steps[steps < step] = step
            for k, row in enumerate(src.currents(times, values)):
                events.append((steps[k], order, src.first_neuron, row))
                order += 1
        else:
            end = max(step, int(np.ceil((op[1] - t0_s) * 1000.0 / dt_ms - 1e-9)))
            runs.append((step, end))
            step = end
    bias = np.array(encoder.bias_currents(), dtype=np.float32)  # held before a first sample
    held = np.tile(bias, (step, 1))
    for at, _, first, row in sorted(events, key=lambda e: (e[0], e[1])):
        held[at:, first : first + len(row)] = row
    params = encoder.population_params()
    steps, neurons = simulate_reference(held, params, dt_ms, Population(params, bias))
    return [
        (steps[(steps >= a) & (steps < b)], neurons[(steps >= a) & (steps < b)]) for a, b in runs
    ]


def _awkward_ops(seed, duration=1.2):
    """Pushes and runs of the hand's streams in uneven chunks, with samples out of time
    order within a push, several samples on one step, and late samples."""
    rng = np.random.default_rng(seed)
    streams = _hand_streams(duration, seed)
    ops, start = [], 0.0
    for end in np.append(np.sort(rng.uniform(0, duration, 5)), duration):
        for source, (times, values) in streams.items():
            m = (times >= start) & (times < end)
            t, v = times[m], values[m]
            if len(t) > 3 and rng.random() < 0.3:  # out of order, and a repeated step
                order = rng.permutation(len(t))
                t, v = np.append(t[order], t[order][0] + 1e-4), np.vstack([v[order], v[:1]])
            if rng.random() < 0.2 and start > 0.1:  # late: for steps already run
                t = np.append(t, start - 0.05)
                v = np.vstack([v, np.full((1, v.shape[1]), 2.5)])
            ops.append(("push", source, t, v))
        ops.append(("run", end))
        start = end
    return ops


@pytest.mark.parametrize("seed, dt_ms", [(0, 1.0), (1, 1.0), (2, 1.0), (0, 0.3), (1, 0.3)])
def test_streaming_encoder_follows_the_numpy_statement(seed, dt_ms):
    encoder, n_spikes = _check_streaming(_awkward_ops(seed), dt_ms)
    assert n_spikes > 1000
    assert encoder.late_samples > 0 or seed  # the sequence has late samples


def _grasp_chunks(chunk_s, duration=3.0):
    streams = _hand_streams(duration, 7)
    edges = np.append(np.arange(0, duration, chunk_s), duration)
    for start, end in zip(edges[:-1], edges[1:]):
        yield end, {s: (t[(t >= start) & (t < end)], v[(t >= start) & (t < end)])
                    for s, (t, v) in streams.items()}  # fmt: skip


def _check_streaming(ops, dt_ms=1.0):
    encoder = HandEncoder(dt_ms=dt_ms)
    got = []
    for op in ops:
        if op[0] == "push":
            encoder.push(*op[1:])
        else:
            spikes = encoder.run_until(op[1])
            assert np.array_equal(spikes.time_s, (spikes.step * dt_ms) * 1e-3)
            got.append((spikes.step, spikes.neuron))
    expected = _reference_runs(ops, dt_ms)
    assert len(got) == len(expected)
    for (gs, gn), (es, en) in zip(got, expected):
        assert np.array_equal(gs, es) and np.array_equal(gn, en)
    return encoder, sum(len(s) for s, _ in got)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_awkward_samples_follow_the_numpy_statement(seed):
    # NaN, infinite and huge values, equal times, temperatures around T_max, in batches
    rng = np.random.default_rng(seed)
    ops, t0 = [], 0.0
    for n in (1, 7, 200, 1, 50):
        for source in ("fingertip", "cell3"):
            times, values = _source_samples(rng, source, n, t0)
            ops.append(("push", source, times, values))
        t0 = times[-1]
        ops.append(("run", t0 + 0.002))
    with np.errstate(all="ignore"):
        _, n_spikes = _check_streaming(ops)
    assert n_spikes > 100


@pytest.mark.parametrize("chunk_s", [0.013, 0.25, 1.0])
def test_streaming_in_chunks_gives_the_batch_spikes(chunk_s):
    encoder, parts = HandEncoder(), []
    for end, chunk in _grasp_chunks(chunk_s):
        for source, (times, values) in chunk.items():
            encoder.push(source, times, values)
        parts.append(encoder.run_until(end))
    batch = encode_trial(_hand_streams(3.0, 7), 3.0)
    assert np.array_equal(np.concatenate([p.step for p in parts]), batch.step)
    assert np.array_equal(np.concatenate([p.neuron for p in parts]), batch.neuron)
    assert len(batch.step) > 1000


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_c_currents_are_the_numpy_currents_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    for source in ("fingertip", "cell3"):
        c_source, numpy_source = (HandEncoder().sources[source] for _ in range(2))
        t0 = 0.0
        for n in (1, 7, 200, 1, 50):  # consecutive batches: the previous sample carries over
            times, values = _source_samples(rng, source, n, t0)
            t0 = times[-1]
            c = c_source.c_currents(times, np.ascontiguousarray(values))
            with np.errstate(all="ignore"):
                ref = numpy_source.currents(times, values)
            assert c.dtype == ref.dtype == np.float32 and c.shape == ref.shape
            assert np.array_equal(c.view(np.uint32), ref.view(np.uint32))


def test_spindles_are_silent_at_rest_and_recruited_by_stretch():
    """No resting discharge (firmware/config.py): an open, still finger's spindles fire
    nothing; held at half its length, Ia and II fire at the model's length rates."""
    t = np.arange(0, 4, 1 / 150)
    neuron, _ = encode_stretch(t, np.zeros((len(t), 1)), seed=1)
    assert len(neuron) == 0
    neuron, _ = encode_stretch(t, np.full((len(t), 1), 0.5), seed=1)
    stretch_mm = 0.5 * DEFAULT_PARAMS["excursion_mm"]
    for afferent, kind in ((0, "ia"), (1, "ii")):
        expected = DEFAULT_PARAMS[kind + "_length_hz_per_mm"] * stretch_mm * (t[-1] - t[0])
        assert abs(np.sum(neuron == afferent) - expected) < 4 * math.sqrt(expected)


def test_spindle_spikes_keep_the_device_frames_one_spike_per_tick():
    """What the host encodes is what the hand sends: the encoder's emitted spikes, put through
    the firmware's own window ring (firmware/windows.py, which merges a neuron's second spike
    in a tick), are encode_stretch's spikes exactly; at a flexed finger's II rates that
    merge removes several per cent of them."""
    t = np.arange(0, 3, 1 / 150)
    lengths = np.clip(np.stack([np.sin(t * (1 + k)) ** 2 for k in range(5)], 1), 0, 1)
    emitted_neuron, emitted_tick = spindle.emitted_spikes(t, lengths, seed=4)

    sent = []

    class Sender:
        def send_spikes(self, t0, window):
            for neuron in range(window.n_neurons):
                base = neuron * window.window
                for j in range(window.counts[neuron]):
                    sent.append((t0 + window.positions[base + j], neuron))

    windows = spindle._load_firmware_module("windows")
    window_ticks = 20
    ring = windows.WindowRing(10, window_ticks, depth=2, sender=Sender())
    period_ticks = 1e6 / 150 / TICK_US
    for k in range(len(t)):  # sample by sample, as the firmware's loop places and sends them
        end = (k + 1) * period_ticks
        batch = (emitted_tick >= k * period_ticks) & (emitted_tick < end)
        ring.add_spikes(
            bytearray(emitted_neuron[batch].tolist()), array("i", emitted_tick[batch].tolist()),
            int(batch.sum()),
        )  # fmt: skip
        ring.flush_before(int(end))
    ring.flush_before(int(emitted_tick.max()) + 2 * window_ticks)
    device = sorted(sent)

    neuron, time_s = encode_stretch(t, lengths, seed=4)
    host = [(int(round((s - t[0]) * 1e6 / TICK_US)), int(n)) for n, s in zip(neuron, time_s)]
    assert ring.dropped > 0.03 * len(emitted_neuron)
    assert sorted(host) == device
    assert len(host) == len(emitted_neuron) - ring.dropped
