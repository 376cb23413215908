"""Another hand's recordings: streams that declare what they measure are encoded by kind
(encoders/by_kind.py), every model trains on them and `neurohand test` scores them; the
paper's hand keeps its own encoders."""

import json

import numpy as np
import pytest
import torch

from neurohand.cli import main
from neurohand.dataset import DatasetError, DatasetWriter, Stream, Trial, events, open_dataset
from neurohand.dataset.kinds import stream_kinds
from neurohand.dataset.spikes import load_spikes, save_spikes
from neurohand.encoders import by_kind
from neurohand.encoders.batch import encode_dataset
from neurohand.encoders.izhikevich import SA_RHEOBASE
from neurohand.encoders.trial import is_this_hand
from neurohand.training.data import Source

RATE_HZ = 100.0
TIPS = ["thumb.F", "index.F", "middle.F"]
JOINTS = ["thumb.angle", "index.angle", "middle.angle", "wrist.angle"]


def _trial(rng, heavy, n=150):
    """1.5 s: the fingers close from 0.3 s and hold; a heavy object is gripped harder and
    closes the fingers less. The wrist never moves; the counter is a sample number."""
    t = np.arange(n) / RATE_HZ
    closing = np.clip((t - 0.3) / 0.4, 0.0, 1.0)[:, None]
    force = (6.0 if heavy else 2.0) * closing * rng.uniform(0.8, 1.2, (1, 3))
    force = force + rng.normal(0.0, 0.01, force.shape)
    angle = (40.0 if heavy else 70.0) * closing * rng.uniform(0.9, 1.1, (1, 3))
    joints = np.column_stack([angle, np.full(n, 10.0)])
    tips = np.column_stack([force, np.arange(n)])
    streams = {
        "tips": Stream(t, tips.astype(np.float32), TIPS + ["sample"], ["N"] * 3 + ["1"], RATE_HZ,
                       kinds=["force"] * 3 + ["none"]),
        "joints": Stream(t, joints.astype(np.float32), JOINTS, ["deg"] * 4, RATE_HZ),
    }  # fmt: skip
    return Trial(labels={"object": "heavy" if heavy else "light"}, streams=streams)


def _write(path, trials, streams=None):
    streams = streams or {n: s.describe() for n, s in trials[0].streams.items()}
    with DatasetWriter(path, "three fingers", {"object": ["light", "heavy"]}, streams,
                       {"name": "test"}) as writer:  # fmt: skip
        for trial in trials:
            writer.add(trial)
    return path


def _hand(path, per_class=8, seed=0):
    rng = np.random.default_rng(seed)
    return _write(path, [_trial(rng, heavy) for heavy in (False, True) * per_class])


@pytest.fixture(scope="module")
def hand(tmp_path_factory):
    root = tmp_path_factory.mktemp("other_hand")
    return {"root": root, "train": _hand(root / "train"), "other": _hand(root / "other", 3, 1)}


def test_kinds_are_declared_or_read_from_units_else_the_error_names_the_channel():
    declared = {"channels": ["a", "b"], "units": ["raw", "raw"], "kinds": ["pressure", "none"]}
    assert stream_kinds("taxels", declared) == ["pressure", "none"]
    assert stream_kinds("j", {"channels": ["q"], "units": ["deg"]}) == ["angle"]
    with pytest.raises(DatasetError, match="stream 'taxels' channel 'b' .unit 'raw'."):
        stream_kinds("taxels", {"channels": ["a", "b"], "units": ["N", "raw"]})
    with pytest.raises(DatasetError, match="unknown kind 'squeeze'"):
        stream_kinds("t", {"channels": ["a"], "kinds": ["squeeze"]})
    with pytest.raises(DatasetError, match="one kind per channel"):
        stream_kinds("t", {"channels": ["a", "b"], "kinds": ["force"]})


def test_the_paper_hand_keeps_its_encoders_and_others_are_encoded_by_kind(hand, tmp_path):
    assert main(["simulate", "grasp", "--out", str(tmp_path / "sim"), "--objects", "mug",
                 "--trials-per-pose", "1", "--no-progress"]) == 0  # fmt: skip
    assert is_this_hand(open_dataset(tmp_path / "sim").manifest["streams"])
    assert not is_this_hand(open_dataset(hand["train"]).manifest["streams"])


def test_each_kind_gets_its_receptors_and_they_follow_the_signal(hand):
    tensor = encode_dataset(open_dataset(hand["train"]), bin_ms=20.0, workers=1)
    names = [c.rsplit(".", 1) for c in tensor.channels]
    assert [r for c, r in names if c.startswith("tips.")] == ["SA", "RA"] * 3  # no "sample"
    assert [r for c, r in names if c.startswith("joints.")] == ["Ia", "II"] * 4
    assert set(tensor.groups) == {"tips", "joints"}
    heavy = tensor.labels["object"] == 1
    sa = [k for k, c in enumerate(tensor.channels) if c.endswith(".SA")]
    counts = tensor.spikes[:, sa].sum(axis=(1, 2))
    assert counts[heavy].min() > counts[~heavy].max()  # a harder grip, more SA spikes
    # nothing before contact: the tare takes the first sample as rest
    assert not tensor.spikes[:, sa, : int(300 / 20)].any()
    ra = [k for k, c in enumerate(tensor.channels) if c.endswith(".RA")]
    assert tensor.spikes[:, ra, 40:].sum() < tensor.spikes[:, ra, 15:35].sum() / 4  # onset
    cal = tensor.meta["encoding"]
    assert cal["streams"]["tips"]["touch_scale"]["force"] == pytest.approx(6.0, rel=0.25)
    assert cal["streams"]["joints"]["low"][3] == cal["streams"]["joints"]["high"][3] == 10.0


def test_the_sa_threshold_sits_at_four_times_the_sensors_noise(hand):
    dataset = open_dataset(hand["train"])
    cal = by_kind.fit(dataset, dataset.manifest["streams"])
    tips = cal["streams"]["tips"]
    scale, bias = tips["touch_scale"]["force"], tips["sa_bias"]["force"]
    threshold = (SA_RHEOBASE - bias) * scale / by_kind.I_SA  # N of p where SA starts firing
    assert 4 * np.sqrt(2) * 0.01 * 0.5 < threshold < 4 * np.sqrt(2) * 0.01 * 2  # noise 0.01 N
    # a press of 0.3 N, well under the unbiased threshold (3.8 / 30 of s_p, about 0.76 N)
    rng = np.random.default_rng(5)
    trial = _trial(rng, heavy=False)
    t = trial.streams["tips"].t
    values = np.array(trial.streams["tips"].values)
    values[:, :3] = np.where(t[:, None] > 0.5, 0.3, 0.0) + rng.normal(0, 0.01, (len(t), 3))
    trial.streams["tips"].values = values
    sa = [k for k, n in enumerate(by_kind.neurons(cal)[0]) if n.startswith("tips.") and
          n.endswith(".SA")]  # fmt: skip
    neuron, time_s = by_kind.encode_trial(trial, cal)
    fired = np.isin(neuron, sa)
    assert fired.sum() > 10 and time_s[fired].min() > 0.5  # silent at rest, then fires
    old = json.loads(json.dumps(cal))  # a version 1 calibration: no bias
    for stream in old["streams"].values():
        del stream["sa_bias"]
    neuron, _ = by_kind.encode_trial(trial, old)
    assert not np.isin(neuron, sa).any()


def test_a_sensor_whose_readings_rarely_change_gets_the_largest_bias():
    parts = [np.zeros((100, 3)), np.full((2, 3), 5.0)]  # quantised: mostly no change at all
    assert by_kind._sa_bias(parts, 10.0, 0.1) == by_kind.SA_BIAS_MAX == 3.6


def test_events_are_spikes_as_counted():
    t = np.array([0.0, 0.01, 0.02])
    stream = Stream(t, np.array([[1.0], [0.0], [3.0]]), ["taxel"], ["events"], 100.0)
    trial = Trial(labels={}, streams={"ev": stream})
    described = {"ev": stream.describe()}
    cal = by_kind.fit([trial], described)
    neuron, time_s = by_kind.encode_trial(trial, cal)
    assert neuron.tolist() == [0] * 4 and time_s.tolist() == [0.0, 0.02, 0.02, 0.02]


def test_another_hands_data_trains_every_model_and_is_scored(hand, capsys):
    for kind in ("snn", "lstm", "transformer"):
        model = hand["root"] / ("%s.pt" % kind)
        assert main(["train", "--data", str(hand["train"]), "--model", kind, "--epochs", "1",
                     "--out", str(model), "--no-progress"]) == 0  # fmt: skip
        capsys.readouterr()
        assert main(["test", "--model", str(model), "--data", str(hand["other"]), "--json"]) == 0
        r = json.loads(capsys.readouterr().out)
        assert r["samples"] == 6 and np.array(r["confusion"]).sum() == 6
        assert torch.load(model, weights_only=True)["temperature"] > 0  # calibrated
        assert sorted(r["classes"]) == ["heavy", "light"]
    assert main(["train", "--data", str(hand["train"]), "--model", "lstm", "--epochs", "1",
                 "--sensors", "joints", "--out", str(hand["root"] / "j.pt"),
                 "--no-progress"]) == 0  # fmt: skip


def test_new_data_is_encoded_with_the_models_calibration(hand):
    model_source = Source(hand["train"])
    trained = model_source.spikes("object")
    other = Source(hand["other"], calibration=trained.spec["encoding"]).spikes("object")
    assert other.spec["encoding"] == trained.spec["encoding"]
    assert other.channels == trained.channels
    refitted = Source(hand["other"]).spikes("object").spec["encoding"]
    assert refitted != trained.spec["encoding"]  # three trials per class fit other scales


def test_the_baselines_read_another_hands_raw_channels(hand):
    inputs = Source(hand["train"]).raw("object")
    assert inputs.channels == ["tips." + c for c in TIPS] + ["joints." + c for c in JOINTS]
    assert inputs.X.shape[0] == 16 and inputs.X.shape[2] == 7
    assert inputs.X[:, -1, 2] == pytest.approx(inputs.X[:, -1, 2])  # finite, interpolated


def test_a_stream_that_never_changes_or_cannot_be_read_is_an_error_naming_it(tmp_path, capsys):
    rng = np.random.default_rng(0)
    trials = [_trial(rng, heavy) for heavy in (False, True)]
    for trial in trials:  # (spindles fire at rest: a still joint is not silent)
        trial.streams["tips"].values[:, :3] = 0.5
    _write(tmp_path / "still", trials)
    with pytest.raises(DatasetError, match="stream 'tips' gives no spikes"):
        encode_dataset(open_dataset(tmp_path / "still"), workers=1)
    trials = [_trial(rng, heavy) for heavy in (False, True)]
    for trial in trials:
        trial.streams["joints"].units = ["furlong"] * 4
    _write(tmp_path / "unknown", trials)
    capsys.readouterr()
    assert main(["encode", "--data", str(tmp_path / "unknown"), "--out",
                 str(tmp_path / "s.npz"), "--no-progress"]) != 0  # fmt: skip
    err = capsys.readouterr().err
    assert "stream 'joints' channel 'thumb.angle' (unit 'furlong')" in err
    assert "Traceback" not in err


def test_a_spike_tensor_of_another_hand_keeps_its_encoding(hand, tmp_path):
    out = tmp_path / "s.npz"
    assert main(["encode", "--data", str(hand["train"]), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0  # fmt: skip
    tensor = load_spikes(out)
    assert tensor.meta["encoding"]["format"] == by_kind.CALIBRATION_FORMAT
    assert tensor.channel_indices("joints") == [
        k for k, g in enumerate(tensor.groups) if g == "joints"
    ]
    with pytest.raises(DatasetError, match="unknown sensor set 'skin'.*joints"):
        tensor.channel_indices("skin")


def test_dataset_split_holds_out_a_stratified_part_with_the_files_unchanged(hand, tmp_path):
    keep, held = tmp_path / "keep", tmp_path / "held"
    (hand["train"] / "README.txt").write_text("keep me")
    assert main(["dataset", "split", str(hand["train"]), "--out", str(keep), str(held),
                 "--held-out", "0.25"]) == 0  # fmt: skip
    whole, a, b = (open_dataset(p) for p in (hand["train"], keep, held))
    assert (len(a), len(b)) == (12, 4)
    assert sorted(e["labels"]["object"] for e in b.entries) == ["heavy", "heavy", "light", "light"]
    files = [e["file"] for e in a.entries + b.entries]
    assert sorted(files) == sorted(e["file"] for e in whole.entries)
    for e in b.entries:
        assert (held / e["file"]).read_bytes() == (hand["train"] / e["file"]).read_bytes()
    assert (held / "README.txt").read_text() == (keep / "README.txt").read_text() == "keep me"
    assert main(["dataset", "split", str(hand["train"]), "--out", str(keep), str(held)]) != 0


def test_event_recordings_become_a_spike_tensor_that_trains(tmp_path):
    rng = np.random.default_rng(0)
    recordings, labels = [], []
    for k in range(12):  # class 1 presses taxel 2 (on events), class 0 releases taxel 0
        n = 40
        taxel = np.full(n, 2 if k % 2 else 0)
        t = np.sort(rng.uniform(0.0, 0.5, n)) + 3.0  # times from some device clock
        recordings.append(events.from_events(taxel, np.full(n, 1 if k % 2 else -1), t))
        labels.append(k % 2)
    tensor = events.spike_tensor(recordings, labels, ["release", "press"], ["a", "b", "c"])
    assert tensor.channels == ["a.off", "a.on", "b.off", "b.on", "c.off", "c.on"]
    assert tensor.spikes[1, 5].sum() == 40 and tensor.spikes[0, 0].sum() == 40
    assert tensor.spikes.sum() == 12 * 40 and tensor.lengths.max() <= 25
    path = tmp_path / "ev.npz"
    save_spikes(path, tensor)
    assert main(["train", "--data", str(path), "--epochs", "1", "--val-fraction", "0",
                 "--out", str(tmp_path / "m.pt"), "--no-progress"]) == 0  # fmt: skip
    tonic_like = np.zeros(3, dtype=[("x", "<i8"), ("y", "<i8"), ("p", "<i8"), ("t", "<i8")])
    tonic_like["x"], tonic_like["y"] = [0, 1, 1], [0, 0, 1]
    tonic_like["p"], tonic_like["t"] = [1, 0, 1], [10, 2000, 4000]
    channel, time_s = events.from_tonic(tonic_like, (2, 2, 2))
    assert channel.tolist() == [1, 2, 7] and time_s == pytest.approx([0.0, 0.00199, 0.00399])
    with pytest.raises(DatasetError, match="fields x, p and t"):
        events.from_tonic(np.zeros(3), (2, 2, 2))
