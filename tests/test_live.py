"""The live system's host side: binning spikes of several sources for a model, segmenting
trials from the grip, the streaming decision, and bench live."""

import json

import numpy as np
import pytest
import torch

from neurohand.cli import main
from neurohand.dataset import DatasetError
from neurohand.dataset.spikes import bin_spikes
from neurohand.live.binner import Binner
from neurohand.live.decision import LiveClassifier
from neurohand.live.segmenter import Segmenter, SegmenterParams
from neurohand.snn import SpikingClassifier
from neurohand.training import modelfile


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


class _Force:
    def __init__(self, t, forces):
        self.host_time_s, self.forces = t, forces


class _Lost:
    lost = True

    def counters(self):
        return {}


def _fingertip_model(sensors="fingertip", seed=1):
    """An untrained SNN over the neurons of a sensor set, as a model file would hold it."""
    from neurohand.encoders.trial import input_neurons
    from neurohand.layout import select

    names, groups = input_neurons()
    channels = [names[k] for k in select(groups, sensors)]
    torch.manual_seed(seed)
    net = SpikingClassifier(len(channels), 2, hidden=(8,)).eval()

    class Fitted:
        network_ = net

    model = {"model": "snn", "classes": ["mug", "can"], "task": "object",
             "inputs": {"channels": channels, "bin_ms": 40.0, "input": "spikes"}}  # fmt: skip
    return model, Fitted()


def _play_grasp(runner, skin=None):
    """A grasp from 1.5 to 4.5 s on the fingertips, fed to the runner as it would arrive;
    the skin is a source that is lost (from the start, unless one is given)."""
    runner.t0 = 0.0
    runner.add_source("skin", skin or _Lost())
    t = np.arange(0, 6, 1 / 350)
    grip = np.clip(np.sin(np.pi * (t - 1.5) / 3.0), 0, None) * 4.0
    forces = np.zeros((len(t), 12))
    forces[:, 2::3] = grip[:, None] / 4  # Fz of each fingertip
    for end in np.arange(0.02, 6.0001, 0.02):
        for k in np.flatnonzero((t >= end - 0.02) & (t < end)):
            runner.on_force(_Force(t[k], forces[k].reshape(4, 3)))
        runner.step(end + runner.margin_s)  # everything up to `end` has arrived
    return t, forces


def test_the_confidence_policy_decides_at_the_first_bin_that_reaches_it():
    from neurohand.live.runner import LiveRunner
    from neurohand.live.timeline import early_decision, timeline

    model, fitted = _fingertip_model()
    reference = LiveRunner(model, fitted)
    _play_grasp(reference)
    [trial], [fed] = reference.trials, reference.trial_inputs
    line = timeline(fitted, fed, trial["window_start_s"], 40.0)
    assert line.decision[-1] == ["mug", "can"].index(trial["decision"])
    assert line.confidence[-1] == pytest.approx(trial["confidence"], rel=1e-5)
    threshold = float(np.median(line.confidence[line.confidence > 0]))
    events = []
    runner = LiveRunner(model, fitted, early_confidence=threshold,
                        on_event=lambda kind, info: events.append((kind, info)))  # fmt: skip
    _play_grasp(runner)
    early = [info for kind, info in events if kind == "early"]
    assert len(early) == 1 and "early" in runner.trials[0]
    index, _ = early_decision(line, threshold)
    assert early[0]["early"]["decision"] == ["mug", "can"][index]
    assert early[0]["early"]["confidence"] >= threshold
    np.testing.assert_array_equal(runner.trial_inputs[0], fed)  # every bin still fed


class _LostAt:
    """A source that stops at a time of the runner's clock."""

    def __init__(self, runner, t_s):
        self.runner, self.t_s = runner, t_s

    @property
    def lost(self):
        return self.runner.encoder.step >= 1000 * self.t_s

    def counters(self):
        return {}


def test_a_lost_sensors_fallback_model_takes_over_from_the_trials_start():
    from neurohand.live.decision import SubsetClassifier
    from neurohand.live.runner import LiveRunner

    main_model, main = _fingertip_model("all", seed=6)  # reads the skin too
    fallback = _fingertip_model("fingertip", seed=1)
    reference = LiveRunner(*fallback)  # the fallback model alone on the same grasp
    _play_grasp(reference)
    at_loss = []  # the main model alone, its probabilities when the skin goes
    alone = LiveRunner(main_model, main, on_event=lambda kind, info: kind == "source-lost"
                       and at_loss.append(alone.live.probabilities()))  # fmt: skip
    _play_grasp(alone, skin=_LostAt(alone, 3.0))
    events, bins_at_loss = [], []

    def on_event(kind, info):
        events.append((kind, info))
        if kind == "fallback":
            bins_at_loss.append(runner.live.bins)

    runner = LiveRunner(main_model, main, fallbacks={"skin": fallback}, on_event=on_event)
    _play_grasp(runner, skin=_LostAt(runner, 3.0))  # mid-grasp
    kinds = [k for k, _ in events]
    assert kinds.count("fallback") == 1 and kinds.index("start") < kinds.index("fallback")
    assert dict(events)["fallback"]["source"] == "skin"
    assert 3.0 <= dict(events)["fallback"]["t"] < 3.2 and dict(events)["fallback"]["in_progress"]
    # the trial in progress: the main model's opinion before the loss times the fallback's
    # on the whole trial (re-fed from its start) over the fallback's before the loss
    [trial], [expected] = runner.trials, reference.trials
    [held], [n] = at_loss, bins_at_loss
    assert held.max() > 0.5 + 1e-3  # the main model had an opinion: it counts
    before = SubsetClassifier(LiveClassifier(*fallback), runner.live.channels)
    before.feed(runner.trial_inputs[0][:, :n])
    assert 0 < n < runner.trial_inputs[0].shape[1]
    joint = held * reference.live.probabilities() / before.probabilities()
    joint /= joint.sum()
    assert trial["decision"] == ["mug", "can"][int(joint.argmax())]
    assert trial["decision"] != expected["decision"]  # here the main model's opinion turns it
    assert trial["confidence"] == pytest.approx(joint.max(), rel=1e-6)
    assert trial["output_spikes"] == expected["output_spikes"] > 0
    assert trial["bins"] == expected["bins"]
    assert isinstance(runner.live, SubsetClassifier)  # the next trial: the fallback alone
    with pytest.raises(ValueError, match="reads 24 channels the main model does not"):
        LiveRunner(*_fingertip_model("proprio"), fallbacks={"skin": fallback})


def test_a_cancelled_trial_at_a_loss_leaves_the_fallback():
    from neurohand.live.decision import JointDecision, SubsetClassifier
    from neurohand.live.runner import LiveRunner

    runner = LiveRunner(*_fingertip_model("all", seed=6),
                        fallbacks={"skin": _fingertip_model("fingertip", seed=1)})  # fmt: skip
    runner.t0 = 0.0
    runner._on_segment("start", 0.5, 1.5)
    runner.add_source("skin", _Lost())
    runner._check_sources(2.0)
    assert isinstance(runner.live, JointDecision)
    runner._on_segment("cancel", 2.5, 2.5)
    assert isinstance(runner.live, SubsetClassifier) and runner.trial is None


class _Opinion:
    """A classifier stand-in whose probabilities are given."""

    classes, channels, bin_ms, bins = ["mug", "can", "cup"], [], 40.0, 5

    def __init__(self, p):
        self.p = np.array(p, dtype=np.float64)

    def probabilities(self):
        return self.p

    def decision(self):
        k = int(self.p.argmax())
        return self.classes[k], float(self.p[k]), 7


def test_a_joint_decision_counts_the_evidence_before_the_loss_once():
    from neurohand.live.decision import JointDecision

    fallback = _Opinion([1 / 3] * 3)  # the fallback before the loss: no output spike yet
    # the main model had no output spike before the loss either: the fallback decides alone
    joint = JointDecision(_Opinion([1 / 3] * 3), fallback)
    fallback.p = np.array([0.5, 0.3, 0.2])
    assert joint.decision() == ("mug", 0.5, 7)
    # it had most of the trial and another opinion: both weigh in
    fallback.p = np.array([1 / 3] * 3)
    joint = JointDecision(_Opinion([0.1, 0.8, 0.1]), fallback)
    fallback.p = np.array([0.5, 0.3, 0.2])
    name, confidence, _ = joint.decision()
    assert (name, confidence) == ("can", pytest.approx(0.24 / (0.05 + 0.24 + 0.02)))
    # what the fallback had seen before the loss the main model saw too: divided out, so a
    # fallback that learnt nothing after the loss leaves the main model's opinion
    fallback.p = np.array([0.6, 0.2, 0.2])
    joint = JointDecision(_Opinion([0.2, 0.7, 0.1]), fallback)
    assert joint.probabilities() == pytest.approx([0.2, 0.7, 0.1])
    fallback.p = np.array([0.3, 0.4, 0.3])  # after the loss it turned to the can
    expected = np.array([0.2 * 0.3 / 0.6, 0.7 * 0.4 / 0.2, 0.1 * 0.3 / 0.2])
    assert joint.probabilities() == pytest.approx(expected / expected.sum())
    # spike shares that exclude each other: the fallback's; a share of 0 before is not divided
    fallback = _Opinion([0, 1, 0])
    joint = JointDecision(_Opinion([0, 0, 1]), fallback)
    fallback.p = np.array([1.0, 0, 0])
    assert joint.decision()[:2] == ("mug", 1)
    fallback.p = np.array([0.5, 0, 0.5])
    joint = JointDecision(_Opinion([0.4, 0.4, 0.2]), fallback)
    fallback.p = np.array([0.5, 0.5, 0])
    assert joint.probabilities() == pytest.approx([2 / 3, 1 / 3, 0])  # 0.4, 0.4 x 0.5, 0
    with pytest.raises(RuntimeError, match="one trial"):
        JointDecision(_Opinion([1 / 3] * 3), fallback).reset()
    other = _Opinion([0.5, 0.5])
    other.classes = ["mug", "can"]
    with pytest.raises(ValueError, match="main model's classes"):
        JointDecision(other, fallback)


def test_only_the_first_lost_source_falls_back():
    from neurohand.live.runner import LiveRunner

    events = []
    runner = LiveRunner(*_fingertip_model("all", seed=2),
                        fallbacks={"skin": _fingertip_model("no-skin", seed=3),
                                   "optoforce": _fingertip_model("no-fingertip", seed=4)},
                        on_event=lambda kind, info: events.append((kind, info)))  # fmt: skip
    runner.add_source("skin", _Lost())
    runner.add_source("optoforce", _Lost())
    runner._check_sources(1.0)
    assert [(info["source"], info["in_progress"]) for kind, info in events
            if kind == "fallback"] == [("skin", False)]  # fmt: skip
    assert len(runner.live.classifier.channels) == len(_fingertip_model("no-skin")[0]
                                                       ["inputs"]["channels"])  # fmt: skip


def test_timeline_measures_the_time_to_a_stable_right_decision():
    from neurohand.live.timeline import Timeline, early_decision, time_to_stable

    line = Timeline(np.array([1.0, 1.1, 1.2, 1.3, 1.4]), np.array([0, 2, 1, 2, 2]),
                    np.array([0.0, 0.3, 0.4, 0.6, 0.9]))  # fmt: skip
    assert time_to_stable(line, 2, contact_s=0.9) == pytest.approx(0.4)  # right from 1.3 s
    assert time_to_stable(line, 1, contact_s=0.9) is None  # the final decision is wrong
    assert early_decision(line, 0.5) == (2, 1.3)
    assert early_decision(line, 0.95) is None


def test_runner_segments_a_grasp_and_feeds_the_offline_bins():
    from neurohand.encoders.hand import encode_trial
    from neurohand.live.runner import LiveRunner

    model, fitted = _fingertip_model()
    events = []
    runner = LiveRunner(model, fitted, on_event=lambda kind, info: events.append((kind, info)))
    t, forces = _play_grasp(runner)
    kinds = [k for k, _ in events]
    assert kinds.count("start") == 1 and kinds.count("final") == 1
    assert kinds.count("source-lost") == 1  # reported once, not fatal
    final = dict(events)["final"]
    # the grip falls below `off` above rest (the rest level took up some of the slow rise
    # before the onset) shortly before the sine ends at 4.5 s
    off = runner.segmenter.params.off
    release = 4.5 - 3 / np.pi * np.arcsin(off / 4)
    assert release - 0.1 < final["release_s"] <= release
    # contact: the first sample 1.5 N above the rest level, on the samples' clock
    lead = runner.segmenter.params.lead_s
    assert final["contact_s"] == pytest.approx(final["window_start_s"] + lead)
    assert final["contact_s"] in t and final["contact_s"] <= final["onset_s"]
    assert final["decision"] in ("mug", "can")
    # what the classifier was fed are the bins an offline encoding of the samples gives
    spikes = encode_trial({"fingertip": (t, forces)}, 6.0)
    layout_names = runner.layout.neuron_names()
    index = {n: k for k, n in enumerate(model["inputs"]["channels"])}
    keep = np.array([layout_names[n] in index for n in spikes.neuron])
    rows = np.array([index[layout_names[n]] for n in spikes.neuron[keep]])
    offline = bin_spikes(rows, spikes.time_s[keep], len(index), 150, 40.0)
    fed = runner.trial_inputs[0]
    first = int(np.floor(final["window_start_s"] / 0.04))
    np.testing.assert_array_equal(fed, offline[:, first : first + fed.shape[1]])


def _small_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "grasps"
    assert main(["simulate", "grasp", "--out", str(out), "--objects", "mug,banana",
                 "--trials-per-pose", "2", "--no-progress"]) == 0  # fmt: skip
    model = out.parent / "snn.pt"
    assert main(["train", "--data", str(out), "--epochs", "1", "--out", str(model),
                 "--no-progress"]) == 0  # fmt: skip
    return model


@pytest.mark.slow
@pytest.mark.live
def test_run_sim_classifies_a_live_grasp(tmp_path_factory, capsys):
    model = _small_model(tmp_path_factory)
    capsys.readouterr()
    assert main(["run", "--sim", "--model", str(model), "--trials", "1", "--json"]) == 0
    events = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    kinds = [e["event"] for e in events]
    assert "start" in kinds and "status" in kinds
    final = [e for e in events if e["event"] == "final"]
    assert len(final) == 1 and not final[0].get("stopped")  # the release was found
    assert final[0]["decision"] in ("mug", "banana") and final[0]["true"]
    status = [e for e in events if e["event"] == "status"][-1]
    assert status["esp32"]["received"] > 0 and status["optoforce"]["received"] > 0
    assert status["skin"]["received"] > 0 and status["esp32"]["aligned"]


@pytest.mark.parametrize("argv, message", [
    (["run", "--sim", "--model", "/nonexistent.pt"], "no such file"),
    (["run", "--model", "m.pt"], "one of the arguments"),
    (["run", "--sim", "--model", "m.pt", "--fallback", "wrist=w.pt"], "SOURCE=MODEL"),
    (["run", "--sim", "--model", "m.pt", "--fallback", "skin"], "SOURCE=MODEL"),
    (["demo", "--trials", "0"], "--trials"),
    (["demo", "--confidence", "1.5"], "--confidence"),
    (["demo", "--fallback-epochs", "-1"], "--fallback-epochs must be >= 0"),
])  # fmt: skip
def test_run_mistakes_are_one_clear_line(argv, message, capsys):
    try:
        code = main(argv)
    except SystemExit as exit:  # argparse's usage errors
        code = exit.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.slow
@pytest.mark.live
def test_record_keeps_a_loadable_dataset_when_killed(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from neurohand.dataset import open_dataset

    out = tmp_path / "recorded"
    code = "import sys; from neurohand.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, "record", "--sim", "--out", str(out),
                             "--label", "mug:top", "--trials", "5"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            manifest = out / "manifest.json"
            if manifest.exists() and len(json.loads(manifest.read_text())["trials"]) >= 1:
                break
            time.sleep(0.2)
        time.sleep(1.0)  # into the next trial: killed with one in progress
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    dataset = open_dataset(out)
    assert len(dataset) >= 1  # it was killed after a complete trial, during the next
    # exactly the complete trials are listed: each file once, no partial or temporary file
    listed = sorted(e["file"] for e in dataset.entries)
    assert listed == sorted(p.name for p in out.glob("trial-*.npz"))
    assert sorted(p.name for p in out.iterdir()) == sorted(listed + ["manifest.json"])
    for k in range(len(dataset)):
        trial = dataset.load(k)
        assert trial.labels["object_pose"] == "mug/top"
        assert set(trial.streams) == {"fingertip", "skin", "stretch"}
        assert trial.streams["stretch"].channels[:2] == ["thumb.angle", "thumb.stretch"]
        assert trial.duration_s > 3


def test_record_rejects_a_bad_label(tmp_path, capsys):
    assert main(["record", "--sim", "--out", str(tmp_path / "r"), "--label", "mug/top"]) == 2
    assert "OBJECT:POSE" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.live
@pytest.mark.parametrize("faults, fallback", [
    ("ber=3e-5,reset_at=4,unplug=skin@5", False),
    ("ber=1e-3,reset_at=4,unplug=skin@5", False),
    ("ber=3e-5,reset_at=4,unplug=skin@5", True),
])  # fmt: skip
def test_run_sim_survives_line_errors_a_reset_and_an_unplugged_sensor(
    tmp_path_factory, capsys, faults, fallback
):
    """The second plan is the issue's harsher line: its HELLO rarely got through, and the
    reset went unseen for 9-13 s, or for good; SESSION frames carry it now. With a fallback
    model trained without the skin, that model takes over when the skin is lost."""
    model = _small_model(tmp_path_factory)
    extra = []
    if fallback:
        no_skin = model.parent / "no-skin.pt"
        assert main(["train", "--data", str(model.parent / "grasps"), "--epochs", "1",
                     "--sensors", "no-skin", "--out", str(no_skin),
                     "--no-progress"]) == 0  # fmt: skip
        extra = ["--fallback", "skin=%s" % no_skin]
    capsys.readouterr()
    assert main(["run", "--sim", "--model", str(model), "--trials", "2", "--json",
                 "--faults", faults, *extra]) == 0  # fmt: skip
    events = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    lost = [e for e in events if e["event"] == "source-lost"]
    assert [e["source"] for e in lost] == ["skin"]
    switched = [e for e in events if e["event"] == "fallback"]
    assert [e["source"] for e in switched] == (["skin"] if fallback else [])
    status = [e for e in events if e["event"] == "status"][-1]
    assert status["esp32"]["resets"] >= 1 and status["skin"]["lost"]
    assert status["esp32"]["crc_errors"] + status["esp32"]["frames_lost"] > 0
    finals = [e for e in events if e["event"] == "final"]
    assert len(finals) == 2  # both grasps classified, before and after the faults
    assert status["optoforce"]["received"] > 2000  # the other sources went on
    statuses = [e for e in events if e["event"] == "status"]
    seen = next(e["t"] for e in statuses if e["esp32"]["resets"] >= 1)
    assert seen < 4 + 3  # the status line shows the reset within a few seconds
    assert all(e["esp32"]["rate_hz"] > 0 for e in statuses if e["t"] > seen + 2)


@pytest.mark.slow
@pytest.mark.live
def test_demo_end_to_end_small(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--train-per-pose", "2", "--sessions", "1",
                 "--epochs", "1", "--trials", "1", "--json"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["trials"] == 1 and result["grasps_played"] == 1
    assert 0 <= result["accuracy"] <= 1 and result["median_decision_latency_ms"] > 0
    assert result["elapsed_s"] > 0 and 0 <= result["calibration_error"] <= 1
    assert result["accuracy"] == result["accuracy_at_release"]  # the default policy
    assert set(result["predictions"][0]) >= {"time_to_stable_s", "release_confidence"}
    for name in ("report.md", "timeline.png", "raster.png", "confusion.png", "model.pt",
                 "model-no-skin.pt"):  # fmt: skip
        assert (out / name).exists(), name
    fallback, _ = modelfile.load(out / "model-no-skin.pt")
    assert fallback["inputs"]["sensors"] == "no-skin"
    assert fallback["classes"] == modelfile.load(out / "model.pt")[0]["classes"]
    assert not any(c.startswith("cell") for c in fallback["inputs"]["channels"])


def test_recorder_skips_stopped_trials_and_adds_late_streams(tmp_path):
    from neurohand.dataset import open_dataset
    from neurohand.live.recorder import Recorder, check_output

    out = tmp_path / "rec"
    rec = Recorder(out, "mug:top", 350.0)
    t = np.arange(0, 2, 1 / 350)
    rec.tap("fingertip", t, np.zeros((len(t), 12)), None)
    rec.on_event("start", {"window_start_s": 0.0})
    rec.on_event("final", {"release_s": 1.5})  # trial 1: the fingertips only
    cells = np.arange(2, 4, 0.01)
    rec.tap("fingertip", t + 2, np.zeros((len(t), 12)), None)
    rec.tap("skin", cells, np.zeros((len(cells), 8)), 3)
    rec.on_event("start", {"window_start_s": 2.0})
    rec.on_event("final", {"release_s": 3.5})  # trial 2: the skin too
    rec.on_event("start", {"window_start_s": 3.6})
    rec.on_event("final", {"release_s": 3.9, "stopped": True})  # cut off: not a trial
    dataset = open_dataset(out)
    assert len(dataset) == 2 and set(dataset.load(1).streams) == {"fingertip", "skin"}
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("not a dataset")
    with pytest.raises(DatasetError, match="holds no dataset"):
        check_output(tmp_path / "other")
    check_output(out)  # a dataset: recorded into further


def _bendlabs_hello(fingers):
    """A HELLO's sensors and RAW columns for Bend Labs sensors (angle, stretch; 1/64 unit)."""
    from types import SimpleNamespace

    from shared_protocol.constants import QTY_ANGLE_DEG, QTY_STRETCH_MM

    columns = [(i, q, 1 / 64) for i in range(len(fingers)) for q in (QTY_ANGLE_DEG, QTY_STRETCH_MM)]
    return SimpleNamespace(sensors=[(0, i, name) for i, name in enumerate(fingers)],
                           raw_channels=columns, sample_rate_mhz=150000)  # fmt: skip


def test_board_calibration_goes_into_the_trials_meta(tmp_path):
    from neurohand.dataset import open_dataset
    from neurohand.encoders.trial import stretch_lengths
    from neurohand.live.recorder import Recorder

    hello = _bendlabs_hello(["thumb", "index", "middle"])
    board = {"thumb": (0.0, 640.0), "index": (64.0, 704.0)}  # counts: mm x 64
    rec = Recorder(tmp_path / "rec", "mug:top", 350.0, stretch_calibration=board)
    t = np.arange(0, 2, 1 / 350)
    rec.tap("fingertip", t, np.zeros((len(t), 12)), None)
    ts = np.arange(0, 2, 1 / 150)
    stretch = np.tile([0.0, 5.0, 0.0, 6.0, 0.0, 2.0], (len(ts), 1))  # mm
    rec.tap("stretch", ts, stretch, hello)
    rec.on_event("start", {"window_start_s": 0.0})
    rec.on_event("final", {"release_s": 1.5})
    trial = open_dataset(tmp_path / "rec").load(0)
    assert trial.meta["stretch_calibration_mm"] == {"thumb": [0.0, 10.0], "index": [1.0, 11.0]}
    assert rec.uncalibrated == ["middle"] and rec.recorded_stretch
    with pytest.raises(DatasetError, match="of 'middle' is missing"):
        stretch_lengths(trial)
    trial.meta["stretch_calibration_mm"]["middle"] = [0.0, 4.0]
    _, lengths = stretch_lengths(trial)
    np.testing.assert_allclose(lengths[0], [0.5, 0.5, 0.5])
    for bad, message in (([2.0, 2.0], "rest == full"), (5, "must be \\[rest, full\\]")):
        trial.meta["stretch_calibration_mm"] = bad
        with pytest.raises(DatasetError, match=message):
            stretch_lengths(trial)
    del trial.meta["stretch_calibration_mm"]  # the simulated hand's 0-13 mm
    np.testing.assert_allclose(stretch_lengths(trial)[1][0], [5 / 13, 6 / 13, 2 / 13])


@pytest.mark.parametrize("text, message", [
    (None, "cannot read"),
    ("{not json", "is not JSON"),
    ("[1, 2]", "must map each finger"),
    ('{"thumb": [0]}', "'thumb' must be [rest, full]"),
    ('{"thumb": [0, true]}', "'thumb' must be [rest, full]"),
    ('{"thumb": [5, 5]}', "rest == full"),
])  # fmt: skip
def test_record_rejects_a_bad_board_calibration(tmp_path, text, message, capsys):
    path = tmp_path / "calibration.json"
    if text is not None:
        path.write_text(text)
    argv = ["record", "--esp32", "/dev/null", "--optoforce", "/dev/null", "--out",
            str(tmp_path / "r"), "--label", "mug", "--stretch-calibration", str(path)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and not (tmp_path / "r").exists()


def test_record_sim_refuses_a_board_calibration(tmp_path, capsys):
    path = tmp_path / "calibration.json"
    path.write_text('{"thumb": [0, 640]}')
    argv = ["record", "--sim", "--out", str(tmp_path / "r"), "--label", "mug",
            "--stretch-calibration", str(path)]  # fmt: skip
    assert main(argv) == 2
    assert "for the real hand" in capsys.readouterr().err


def test_record_warns_of_stretch_without_its_calibration(tmp_path, capsys):
    from types import SimpleNamespace

    from neurohand.cli.record import _warn_calibration
    from neurohand.live.recorder import Recorder

    hello = _bendlabs_hello(["thumb", "index"])
    cases = [(None, "no --stretch-calibration"), ({"thumb": (0, 640)}, "no calibration for index")]
    for calibration, message in cases:
        rec = Recorder(tmp_path / "rec", "mug", 350.0, stretch_calibration=calibration)
        args = SimpleNamespace(sim=False, stretch_calibration=calibration and "cal.json")
        _warn_calibration(args, rec)
        assert capsys.readouterr().err == ""  # no stretch recorded: nothing to say
        rec.tap("stretch", np.arange(3) / 150, np.zeros((3, 4)), hello)
        _warn_calibration(args, rec)
        assert message in capsys.readouterr().err


def test_a_cord_sensors_volts_are_its_length(tmp_path):
    from types import SimpleNamespace

    from neurohand.dataset import open_dataset
    from neurohand.encoders.trial import stretch_lengths
    from neurohand.live.recorder import Recorder
    from shared_protocol.constants import QTY_VOLT

    hello = SimpleNamespace(sensors=[(1, 0, "ring")], raw_channels=[(0, QTY_VOLT, 0.000125)],
                            sample_rate_mhz=150000)  # fmt: skip
    rec = Recorder(tmp_path / "rec", "mug", 350.0, stretch_calibration={"ring": (800, 16800)})
    t = np.arange(0, 2, 1 / 350)
    rec.tap("fingertip", t, np.zeros((len(t), 12)), None)
    rec.tap("stretch", t, np.full((len(t), 1), 1.1), hello)  # V: halfway
    rec.on_event("start", {"window_start_s": 0.0})
    rec.on_event("final", {"release_s": 1.5})
    trial = open_dataset(tmp_path / "rec").load(0)
    assert trial.streams["stretch"].channels == ["ring.volt"]
    np.testing.assert_allclose(trial.meta["stretch_calibration_mm"]["ring"], [0.1, 2.1])
    np.testing.assert_allclose(stretch_lengths(trial)[1], 0.5, rtol=1e-6)


def test_train_names_the_trial_whose_calibration_lacks_a_finger(tmp_path, capsys):
    from neurohand.live.recorder import Recorder

    fingers = ["thumb", "index", "middle", "ring", "little"]
    hello = _bendlabs_hello(fingers)
    board = {f: (0.0, 640.0) for f in fingers[:4]}  # no "little"
    for label in ("mug:top", "banana:top"):
        rec = Recorder(tmp_path / "rec", label, 350.0, stretch_calibration=board)
        t, ts = np.arange(0, 2, 1 / 350), np.arange(0, 2, 1 / 150)
        rec.tap("fingertip", t, np.zeros((len(t), 12)), None)
        rec.tap("stretch", ts, np.zeros((len(ts), 10)), hello)
        rec.on_event("start", {"window_start_s": 0.0})
        rec.on_event("final", {"release_s": 1.5})
    argv = ["train", "--data", str(tmp_path / "rec"), "--out", str(tmp_path / "m.pt"),
            "--epochs", "1"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "trial-00001.npz" in err and "'little' is missing" in err and "Traceback" not in err


def test_the_simulated_hand_replays_each_trials_skin_packets_at_their_times():
    """The live skin sends what the datasets hold: a trial's skin stream is already its
    cells' send-on-delta output, so each sample goes out once, at the trial's start plus its
    own time, and in the gaps the held value goes on as heartbeats."""
    from hil_sim.live_hand import SimulatedHand
    from hil_sim.skin import HEARTBEAT_S

    hand = SimulatedHand.random(2, 5, gap_s=1.0)
    for cell in (1, 6):
        replay = hand.skin_replay(cell)
        for scheduled, trial in zip(hand.schedule, hand.trials):
            s = trial.streams["skin"]
            rows = np.flatnonzero(s.source == cell)
            inside = (replay.times >= scheduled.start_s) & (replay.times < scheduled.end_s)
            assert np.allclose(replay.times[inside], scheduled.start_s + s.t[rows], atol=1e-9)
            assert np.array_equal(replay.values[inside], s.values[rows])
        gaps = np.diff(replay.times)
        assert gaps.min() >= 0 and gaps.max() <= HEARTBEAT_S + 0.005  # one sample's lateness
        assert replay.times[-1] >= hand.duration_s
        before_first = replay.times < hand.schedule[0].start_s
        first_rows = np.flatnonzero(hand.trials[0].streams["skin"].source == cell)
        held = hand.trials[0].streams["skin"].values[first_rows[0]]
        assert before_first.sum() >= 9 and np.all(replay.values[before_first] == held)


def _lag_s(t, y, hand_t, hand_y, run_s):
    """The delay (s) at which the samples (t, y) received in [0, run_s] best match the
    hand's own signal (hand_t, hand_y), by correlation."""
    grid = np.arange(max(0.0, t[0]), min(run_s, t[-1]), 0.002)
    got = np.interp(grid, t, y)
    got = got - got.mean()
    lags = np.arange(-0.2, 0.6, 0.002)
    score = []
    for lag in lags:
        ref = np.interp(grid - lag, hand_t, hand_y)
        ref = ref - ref.mean()
        score.append(got @ ref / np.sqrt((got @ got) * (ref @ ref)))
    return lags[int(np.argmax(score))]


@pytest.mark.slow
@pytest.mark.live
def test_sim_link_plays_every_stream_on_the_hands_timeline():
    """The fingertip DAQ, the skin and the firmware's stretch show the hand's schedule at
    the same time (the link's origin), even when the stretch trace is slow to build."""
    import time

    from hil_sim.live_hand import SimulatedHand
    from hil_sim.live_run import SimulatedHandLink
    from hil_sim.traces import TRACE_RATE_HZ
    from neurohand.link.receiver import Receiver
    from neurohand.sensors.optoforce import OptoForceDAQ
    from neurohand.sensors.skin import SkinReader

    hand = SimulatedHand.random(1, 1, first_s=0.5)  # contact at ~1.7 s, the thumb flexes ~3.5 s
    trace = hand.stretch_trace()
    hand.stretch_trace = lambda: (time.sleep(0.3), trace)[1]  # as slow as 14 trials' build
    run_s = 5.0
    tips, skin, raw = [], [], []
    with SimulatedHandLink(hand, seed=1) as link:
        receiver = Receiver(link.ports["esp32"], on_raw=raw.append).start()
        daq = OptoForceDAQ(link.ports["optoforce"], on_sample=tips.append)
        reader = SkinReader(port=link.ports["skin"], on_sample=skin.append)
        try:
            daq.start()
            reader.start()
            time.sleep(max(0.0, run_s - (time.monotonic() - link.origin_s)))
        finally:
            for source in (daq, reader, receiver):
                source.close()
    raw_channels = receiver.hello.raw_channels

    grid = np.arange(-1.0, run_s + 1.0, 0.002)
    t = np.array([s.host_time_s for s in tips]) - link.origin_s
    grip = [np.linalg.norm(s.forces, axis=1).sum() for s in tips]
    hand_grip = [np.linalg.norm(hand.fingertip(x), axis=1).sum() for x in grid]
    lag_tips = _lag_s(t, grip, grid, hand_grip, run_s)

    cell = [s for s in skin if s.cell_id == 3]
    t = np.array([s.host_time_s for s in cell]) - link.origin_s
    source = hand.skin_source(3)
    hand_skin = [sum(source(x)[0]) for x in grid]
    lag_skin = _lag_s(t, [sum(s.forces) for s in cell], grid, hand_skin, run_s)

    aligned = [b for b in raw if b.host_s is not None]
    t = np.concatenate([b.host_s for b in aligned]) - link.origin_s
    col = [c[:2] for c in raw_channels].index((0, 1))  # the thumb's stretch_mm
    stretch = np.concatenate([b.values[:, col] for b in aligned])
    trace_t = np.arange(len(trace[1])) / TRACE_RATE_HZ
    lag_stretch = _lag_s(t, stretch, trace_t, trace[1][:, 0], run_s)
    lags = {"fingertip": lag_tips, "skin": lag_skin, "stretch": lag_stretch}
    # a few ms when aligned (the host clock's early alignment can add some); the DAQ and skin
    # lagged by the trace's build and more (~0.35 s here) when they ran from their own start
    assert all(abs(lag) < 0.05 for lag in lags.values()), lags


def test_a_lost_sensor_stops_driving_its_receptors():
    """The encoder holds each sample's currents until the next: a DAQ that is unplugged
    mid-grasp must not leave its SA neurons firing at the last force it sent."""
    from neurohand.live.runner import LiveRunner

    model, fitted = _fingertip_model()

    def spikes_after(release):
        runner = LiveRunner(model, fitted)
        t = np.arange(0, 1, 1 / 350)
        forces = np.tile([0.0, 0.0, 3.0], (len(t), 4))  # a held 3 N on every fingertip
        runner.encoder.push("fingertip", t, forces)
        if release:
            runner._release("optoforce", 1.0)
        spikes = runner.encoder.run_until(3.0)
        return int((spikes.time_s > 1.1).sum())

    assert spikes_after(release=False) > 100  # the held samples go on driving the neurons
    assert spikes_after(release=True) == 0


def test_recording_never_overwrites_a_trial(tmp_path):
    """Three trials, the second removed from the manifest and deleted by hand, one more
    recorded: it gets a new name, the listed trial-00003 is untouched, and the dataset
    checks."""
    import json

    from neurohand.cli import main
    from neurohand.dataset import open_dataset
    from neurohand.live.recorder import Recorder

    out = tmp_path / "rec"

    def record(n, start=0.0):
        rec = Recorder(out, "mug:top", 350.0)
        for k in range(n):
            t0 = start + 2 * k
            t = np.arange(t0, t0 + 2, 1 / 350)
            rec.tap("fingertip", t, np.full((len(t), 12), k + start), None)
            rec.on_event("start", {"window_start_s": t0})
            rec.on_event("final", {"release_s": t0 + 1.5})
        return rec.written

    assert record(3) == ["trial-00001.npz", "trial-00002.npz", "trial-00003.npz"]
    third = (out / "trial-00003.npz").read_bytes()
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["trials"] = [t for t in manifest["trials"] if t["file"] != "trial-00002.npz"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "trial-00002.npz").unlink()
    (out / "trial-00005.npz").write_bytes(b"someone else's file")
    assert record(2, start=10.0) == ["trial-00004.npz", "trial-00006.npz"]
    assert (out / "trial-00003.npz").read_bytes() == third
    assert (out / "trial-00005.npz").read_bytes() == b"someone else's file"
    files = [t["file"] for t in open_dataset(out).manifest["trials"]]
    assert files == ["trial-00001.npz", "trial-00003.npz", "trial-00004.npz", "trial-00006.npz"]
    assert main(["dataset", "check", str(out), "--no-progress"]) == 0
