"""The live system's host side: binning spikes of several sources for a model, segmenting
trials from the grip, the streaming decision, and bench live."""

import json

import numpy as np
import pytest
import torch

from neurohand.cli import main
from neurohand.encoders.trial import bin_spikes
from neurohand.live.binner import Binner
from neurohand.live.decision import LiveClassifier
from neurohand.live.segmenter import Segmenter, SegmenterParams
from neurohand.snn import SpikingClassifier


def test_binner_maps_sources_to_model_channels():
    b = Binner(["x.SA", "y.RA", "stretch0.Ia"], bin_ms=10.0)
    b.register("host", ["x.SA", "unused.SA", "y.RA"])
    b.register("esp32", ["stretch0.Ia", "stretch0.II"])
    assert b.missing_channels() == []
    b.add("host", [0, 1, 2, 2], [0.001, 0.002, 0.009, 0.011])
    b.add("esp32", [0, 1], [0.015, 0.015])
    first = b.take(0.01)
    np.testing.assert_array_equal(first, [[1], [1], [0]])
    second = b.take(0.025)  # bin 1 ends at 0.02, bin 2 is not complete
    np.testing.assert_array_equal(second, [[0], [1], [1]])
    assert b.unused_spikes == 2  # unused.SA and stretch0.II
    b.add("host", [0], [0.005])  # for a bin already taken
    assert b.late_spikes == 1
    assert b.take(0.03).shape == (3, 1)


def test_binner_equals_offline_binning_at_bin_edges():
    rng = np.random.default_rng(3)
    step = np.arange(0, 5000)  # 1 ms steps: many spikes on 40 ms edges
    neuron = rng.integers(0, 4, 3000)
    time_s = np.sort(rng.choice(step, 3000)) * 1e-3
    offline = bin_spikes(neuron, time_s, 4, 125, 40.0)
    b = Binner(["n%d" % k for k in range(4)], 40.0)
    b.register("s", ["n%d" % k for k in range(4)])
    live = []
    for end in np.arange(0.02, 5.0001, 0.02):  # 20 ms chunks of spikes, as a live host
        m = (time_s >= end - 0.02 - 1e-12) & (time_s < end - 1e-12)
        b.add("s", neuron[m], time_s[m])
        live.append(b.take(end))
    np.testing.assert_array_equal(np.concatenate(live, axis=1), offline)
    assert b.late_spikes == 0


def test_binner_reports_channels_no_source_provides():
    b = Binner(["a", "b"], 20.0)
    b.register("host", ["a"])
    assert b.missing_channels() == ["b"]


def _grip(t):
    """0 N, a 2 s grasp at 3 N from 1 s, a 0.1 s touch at 5 s, noise around the thresholds."""
    g = np.where((t >= 1) & (t < 3), 3.0, 0.0)
    g = np.where((t >= 5) & (t < 5.1), 3.0, g)
    return g + np.where((t > 2) & (t < 2.05), -2.9, 0.0)  # a brief dip must not end it


def test_segmenter_finds_grasps_and_ignores_touches():
    seg = Segmenter(SegmenterParams(on=0.5, off=0.2, hold_s=0.3, lead_s=1.0, min_trial_s=0.5))
    events = []
    for t in np.arange(0, 7, 0.01):
        e = seg.update(t, _grip(t))
        if e:
            events.append(e)
    assert [kind for kind, _ in events] == ["start", "end", "start", "cancel"]
    # onset 1 s less the lead; release where the grip fell; a touch cancelled after the hold
    assert [t for _, t in events] == pytest.approx([0.0, 3.0, 4.0, 5.4], abs=0.011)


def test_segmenter_refuses_bad_thresholds():
    with pytest.raises(ValueError, match="on > off"):
        Segmenter(SegmenterParams(on=0.1, off=0.2))


def _live(n_in=6, classes=3):
    torch.manual_seed(0)
    net = SpikingClassifier(n_in, classes, hidden=(16,)).eval()
    for block in net.blocks:
        block.synapse.linear.weight.data *= 4

    class Fitted:
        network_ = net

    model = {"model": "snn", "classes": ["a", "b", "c"][:classes],
             "inputs": {"channels": ["c%d" % k for k in range(n_in)], "bin_ms": 20.0}}  # fmt: skip
    return net, LiveClassifier(model, Fitted())


def test_live_decision_equals_the_batch_network():
    net, live = _live()
    x = (torch.rand(1, 6, 90) < 0.3).float()
    assert live.decision() == ("a", 0.0, 0)
    for start in range(0, 90, 7):
        live.feed(x[0, :, start : start + 7].numpy())
    name, confidence, spikes = live.decision()
    with torch.no_grad():
        counts = net(x).sum(dim=-1)[0]
    assert spikes == int(counts.sum()) > 0
    assert name == "abc"[int(counts.argmax())]
    assert confidence == pytest.approx(float(counts.max() / counts.sum()))
    live.reset()
    assert live.bins == 0 and live.decision()[2] == 0


def test_live_classifier_needs_a_spiking_model():
    with pytest.raises(ValueError, match="spiking model"):
        LiveClassifier({"model": "lstm"}, None)


def test_bench_live_json(capsys):
    assert main(["bench", "live", "--json", "--seconds", "2"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert 0 < result["realtime_fraction"] and result["bins"] == 50
    assert result["decision_latency_ms"]["median"] > 0 and result["late_spikes"] == 0
