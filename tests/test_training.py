"""Training and evaluation: the spike-tensor format, the encoding of trials into the network's
input neurons, the fit / predict estimator of the three models, model files, the paper's
evaluation protocol, NIR export into snnTorch, and the train / evaluate / export / encode /
bench snn commands."""

import json
import zipfile

import numpy as np
import pytest
import torch

from neurohand.cli import main
from neurohand.dataset import DatasetError, open_dataset
from neurohand.dataset.spikes import SpikeTensor, bin_spikes, load_spikes, save_spikes
from neurohand.encoders.batch import encode_dataset
from neurohand.encoders.trial import input_neurons, trial_spikes
from neurohand.layout import select
from neurohand.snn import SpikingClassifier, Stepper, input_gains
from neurohand.training import calibration, modelfile, networks
from neurohand.training.data import Source
from neurohand.training.estimator import Classifier
from neurohand.training.evaluate import plan, split, tables

TINY_SNN = {"hidden": [16, 16]}


@pytest.fixture(scope="module")
def tensor(grasps):
    return encode_dataset(open_dataset(grasps), bin_ms=20.0, workers=1)


def test_input_neurons_are_the_paper_s_groups():
    names, groups = input_neurons()
    assert len(names) == len(set(names)) == 111
    counts = {g: groups.count(g) for g in set(groups)}
    assert counts == {"fingertip": 24, "skin-force": 42, "skin-accel": 21, "skin-temp": 14,
                      "proprio": 10}  # fmt: skip
    assert len(select(groups, "all")) == 97  # the temperatures left out, as the paper does
    assert names[-2:] == ["stretch4.Ia", "stretch4.II"]
    with pytest.raises(ValueError, match="unknown sensor set"):
        select(groups, "nose")


def test_bin_spikes_counts_per_bin_and_clips():
    neuron = np.array([0, 0, 1, 1, 1, 0])
    time_s = np.array([0.0, 0.0199, 0.02, 0.039, 0.5, -0.001])
    counts = bin_spikes(neuron, time_s, 2, 3, 20.0)
    np.testing.assert_array_equal(counts, [[2, 0, 0], [0, 2, 0]])  # 0.5 s is past the end
    many = bin_spikes(np.zeros(300, int), np.zeros(300), 1, 1, 20.0)
    assert many.dtype == np.uint8 and many[0, 0] == 255


def test_a_trial_encodes_into_every_group(grasps, tensor):
    trial = open_dataset(grasps).load(0)
    neuron, time_s = trial_spikes(trial)
    assert neuron.max() < 111 and time_s.min() >= 0
    assert tensor.spikes.shape[:2] == (24, 111)
    assert tensor.lengths.max() == tensor.spikes.shape[2]
    for group in ("fingertip", "skin-force", "proprio"):
        assert tensor.spikes[:, tensor.channel_indices(group)].sum() > 0, group
    again = trial_spikes(trial)
    np.testing.assert_array_equal(neuron, again[0])  # seeded spindle draws


def test_spike_tensor_round_trip_and_bad_files(tensor, tmp_path):
    path = tmp_path / "s.npz"
    save_spikes(path, tensor)
    back = load_spikes(path)
    np.testing.assert_array_equal(back.spikes, tensor.spikes)
    np.testing.assert_array_equal(back.labels["object_pose"], tensor.labels["object_pose"])
    assert back.channels == tensor.channels and back.bin_ms == 20.0
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DatasetError, match="t.npz"):
        load_spikes(truncated)
    with pytest.raises(DatasetError, match="no such file"):
        load_spikes(tmp_path / "missing.npz")
    bad = SpikeTensor(tensor.spikes, tensor.lengths, 20.0, tensor.channels, tensor.groups,
                      {"object": ["a"]}, {"object": np.full(len(tensor), 3)})  # fmt: skip
    save_spikes(tmp_path / "bad.npz", bad)
    with pytest.raises(DatasetError, match="labels.object"):
        load_spikes(tmp_path / "bad.npz")
    # the spikes' compressed bytes damaged inside the archive (the deflate stream breaks)
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        member = archive.getinfo("spikes.npy")
        start = member.header_offset + 30 + len(member.filename.encode()) + len(member.extra)
    data[start + 10 : start + 2000] = bytes(range(256)) * 7 + bytes(1990 - 256 * 7)
    (tmp_path / "damaged.npz").write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="damaged.npz: not a readable spike-tensor file"):
        load_spikes(tmp_path / "damaged.npz")


def test_evaluate_takes_the_tasks_the_data_has_labels_for(tensor, tmp_path, capsys):
    """Another hand's recording may name objects only: without --tasks, evaluate runs the
    tasks its labels allow."""
    objects = SpikeTensor(tensor.spikes, tensor.lengths, 20.0, tensor.channels, tensor.groups,
                          {"object": tensor.label_sets["object"]},
                          {"object": tensor.labels["object"]})  # fmt: skip
    path = tmp_path / "objects.npz"
    save_spikes(path, objects)
    assert main(["evaluate", "--data", str(path), "--models", "snn", "--repeats", "1",
                 "--epochs", "1", "--json", "-", "--no-progress"]) == 0  # fmt: skip
    assert list(json.loads(capsys.readouterr().out)["table1"]["snn"]) == ["object"]
    assert main(["evaluate", "--data", str(path), "--tasks", "object-pose", "--repeats", "1",
                 "--no-progress"]) == 2  # fmt: skip
    assert "no 'object_pose' labels (this data has object)" in capsys.readouterr().err


def test_rebinning_a_spike_file_keeps_every_spike(tensor, tmp_path):
    path = tmp_path / "s.npz"
    save_spikes(path, tensor)
    source = Source(path)
    coarse = source.spikes("object", bin_ms=60.0)
    fine = source.spikes("object")
    assert coarse.X.shape[2] == -(-fine.X.shape[2] // 3)
    assert coarse.X.sum() == fine.X.sum()
    with pytest.raises(DatasetError, match="whole multiple"):
        source.spikes("object", bin_ms=30.0)


def _separable(n_per_class=12, classes=3, channels=6, steps=30, seed=0):
    """Spike counts where class k drives channel k hard."""
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(classes), n_per_class)
    X = (rng.random((len(y), channels, steps)) < 0.05).astype(np.float32)
    X[np.arange(len(y)), y] += 1.0
    return X, y


def test_snn_classifier_learns_a_separable_problem():
    X, y = _separable()
    seen = []
    clf = Classifier("snn", epochs=25, learning_rate=1e-2, val_fraction=0.0, batch_size=8,
                     settings=TINY_SNN, progress=seen.append)  # fmt: skip
    clf.fit(X, y)
    assert clf.score(X, y) >= 0.9
    assert len(seen) == 25 and seen[-1]["train_loss"] < seen[0]["train_loss"]
    proba = clf.predict_proba(X)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=1e-5)


@pytest.mark.parametrize("model", ["lstm", "transformer"])
def test_a_training_whose_loss_is_not_finite_stops_with_an_error(model):
    X, y = _separable()
    X[3, 0, 5] = np.nan  # what a NaN sample in a trial would become (read_trial refuses it)
    clf = Classifier(model, epochs=2, val_fraction=0.0)
    with pytest.raises(ValueError, match="training diverged: the loss became nan"):
        clf.fit(X.transpose(0, 2, 1), y)


def test_temperature_scaling_recovers_a_known_temperature_and_keeps_decisions():
    rng = np.random.default_rng(0)
    scores = rng.normal(0.0, 3.0, (4000, 5))
    p = calibration.probabilities(scores, 2.0)
    y = np.array([rng.choice(5, p=row) for row in p])
    t = calibration.fit_temperature(scores, y)
    assert t == pytest.approx(2.0, rel=0.1)
    q = calibration.probabilities(scores, t)
    np.testing.assert_array_equal(q.argmax(1), scores.argmax(1))
    conf, right = q.max(1), q.argmax(1) == y
    assert calibration.expected_calibration_error(conf, right) < 0.03
    raw = calibration.probabilities(scores, 0.2)  # overconfident: every decision near 1.0
    assert calibration.expected_calibration_error(raw.max(1), right) > 0.2
    assert calibration.expected_calibration_error([0.9, 0.9, 0.3], [1, 0, 0]) == pytest.approx(
        (2 * abs(0.5 - 0.9) + abs(0.0 - 0.3)) / 3
    )


def test_fit_calibrates_on_the_validation_part():
    X, y = _separable(n_per_class=20)
    clf = Classifier("snn", epochs=4, learning_rate=1e-2, settings=TINY_SNN, val_fraction=0.3,
                     seed=1).fit(X, y)  # fmt: skip
    _, X_val, _, y_val = clf._split(X, y)
    scores = clf._outputs(torch.from_numpy(X_val)).sum(-1).numpy()
    assert clf.temperature_ == pytest.approx(calibration.fit_temperature(scores, y_val))
    proba = clf.predict_proba(X)
    np.testing.assert_allclose(proba.sum(1), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(proba.argmax(1), clf.predict(X))


def test_early_stopping_keeps_the_best_epoch_and_checkpoints():
    X, y = _separable()
    saved = []
    clf = Classifier("snn", epochs=40, learning_rate=1e-2, patience=2, batch_size=8,
                     settings=TINY_SNN,
                     checkpoint=lambda c: saved.append(c.best_epoch_))  # fmt: skip
    clf.fit(X, y)
    val = [h["val_accuracy"] for h in clf.history_]
    assert len(val) < 40 or max(val) == val[-1]
    assert saved[-1] == clf.best_epoch_ == len(val) - int(np.argmax(val[::-1]))  # the last best
    assert len(val) - clf.best_epoch_ <= 2 or len(val) == 40


def test_an_epoch_as_good_as_the_best_is_kept_and_training_goes_on():
    X, y = _separable()
    scripted = iter([0.5, 0.8, 0.7, 0.8, 0.8, 0.6, 0.6, 0.9, 0.9])

    class Scripted(Classifier):
        def _accuracy(self, X, y):
            return next(scripted)

    clf = Scripted("snn", epochs=9, patience=2, settings=TINY_SNN).fit(X, y)
    # epochs 4 and 5 tie the best (0.8) and keep training going; 6 and 7 do not
    assert (len(clf.history_), clf.best_epoch_) == (7, 5)


def test_the_learning_rate_is_annealed_over_the_epoch_budget():
    X, y = _separable()
    rates = []

    class Spy(Classifier):
        def _epoch(self, X, y, optimizer, generator):
            rates.append(optimizer.param_groups[0]["lr"])
            return super()._epoch(X, y, optimizer, generator)

    Spy("snn", epochs=4, learning_rate=1e-2, val_fraction=0.0, settings=TINY_SNN).fit(X, y)
    np.testing.assert_allclose(rates, [1e-2 * (1 + np.cos(np.pi * e / 4)) / 2 for e in range(4)])
    rates.clear()
    Spy("snn", epochs=3, learning_rate=1e-2, val_fraction=0.0, settings=TINY_SNN,
        schedule="constant").fit(X, y)  # fmt: skip
    assert rates == [1e-2] * 3
    with pytest.raises(ValueError, match="schedule"):
        Classifier("snn", schedule="step").fit(X, y)


def test_fit_is_reproducible_with_a_seed():
    X, y = _separable()
    a = Classifier("snn", epochs=3, settings=TINY_SNN, seed=4).fit(X, y)
    b = Classifier("snn", epochs=3, settings=TINY_SNN, seed=4).fit(X, y)
    for pa, pb in zip(a.network_.parameters(), b.network_.parameters()):
        assert torch.equal(pa, pb)


def test_sensor_dropout_silences_whole_sources_of_some_training_samples(monkeypatch):
    X, y = _separable(n_per_class=16, channels=6)
    X[:, 3:] = X[:, :3]  # two sources, columns 0-2 and 3-5, each carries the class
    sources = ([0, 1, 2], [3, 4, 5])
    seen = []  # the batches the network trains on
    build = networks.build

    def build_and_watch(*args):
        network = build(*args)
        network.register_forward_pre_hook(
            lambda module, inputs: seen.append(inputs[0].clone()) if module.training else None
        )
        return network

    monkeypatch.setattr(networks, "build", build_and_watch)
    clf = Classifier("snn", epochs=20, learning_rate=1e-2, val_fraction=0.0, batch_size=8,
                     settings=TINY_SNN, source_dropout=0.5, sources=sources).fit(X, y)  # fmt: skip
    rows = torch.cat(seen)
    silent = [rows[:, c].sum(dim=(1, 2)) == 0 for c in sources]
    assert silent[0].any() and silent[1].any()
    assert not (silent[0] & silent[1]).any()  # one source at a time
    assert 0.35 < float((silent[0] | silent[1]).float().mean()) < 0.65
    trials = {tuple(r.flatten().tolist()) for r in torch.from_numpy(X)}
    assert all(tuple(r.flatten().tolist()) in trials for r in rows[~(silent[0] | silent[1])])
    assert np.array_equal(X[:, 3:], X[:, :3])  # the caller's data untouched
    for columns in sources:  # so trained, it classifies with either source silenced
        silenced = X.copy()
        silenced[:, columns] = 0
        assert clf.score(silenced, y) >= 0.9


def test_fine_tuning_starts_from_the_init_model_s_weights_of_the_kept_inputs(monkeypatch):
    X, y = _separable(n_per_class=16, channels=6)
    full = Classifier("snn", epochs=15, learning_rate=1e-2, val_fraction=0.0, batch_size=8,
                      settings=TINY_SNN, seed=1).fit(X, y)  # fmt: skip
    keep = [0, 1, 2, 5]
    started = []
    start = Classifier._start_from_init

    def record(self):
        start(self)
        started.append({k: v.clone() for k, v in self.network_.state_dict().items()})

    monkeypatch.setattr(Classifier, "_start_from_init", record)
    tuned = Classifier("snn", epochs=1, learning_rate=1e-9, val_fraction=0.0, batch_size=8,
                       settings=TINY_SNN, seed=2, init=full, init_columns=keep)  # fmt: skip
    tuned.fit(X[:, keep], y)
    monkeypatch.undo()
    before = full.network_.state_dict()
    for key, value in started[0].items():
        if key.endswith(("input_gain", "input_centre")):  # fitted on the tuned model's data
            continue
        expected = before[key][:, keep] if key == "blocks.0.synapse.linear.weight" else before[key]
        assert torch.equal(value, expected), key
    # at a learning rate of ~0 the tuned model still classifies as the full one did
    assert tuned.score(X[:, keep], y) >= 0.9
    with pytest.raises(ValueError, match="init_columns must name"):
        bad = Classifier("snn", epochs=1, settings=TINY_SNN, init=full, init_columns=[0, 9])
        bad.fit(X[:, :2], y)
    with pytest.raises(ValueError, match="classes and settings"):
        Classifier("snn", epochs=1, settings={"hidden": [8, 8]}, init=full).fit(X, y)
    with pytest.raises(ValueError, match="fitted snn Classifier"):
        Classifier("snn", epochs=1, settings=TINY_SNN, init=Classifier("snn")).fit(X, y)


def test_sensor_dropout_off_trains_as_without_it():
    X, y = _separable()
    a = Classifier("snn", epochs=2, settings=TINY_SNN, seed=3).fit(X, y)
    b = Classifier("snn", epochs=2, settings=TINY_SNN, seed=3, sources=([0, 1],)).fit(X, y)
    for pa, pb in zip(a.network_.parameters(), b.network_.parameters()):
        assert torch.equal(pa, pb)


@pytest.mark.parametrize("options, message", [
    ({"source_dropout": 1.0, "sources": ([0],)}, "source_dropout must be in"),
    ({"source_dropout": 0.2}, "needs the sources' input columns"),
    ({"source_dropout": 0.2, "sources": ([0, 9],)}, "must lie in 0..5"),
    ({"model": "lstm", "source_dropout": 0.2, "sources": ([0],)}, "is for the SNN"),
])  # fmt: skip
def test_bad_sensor_dropout_arguments(options, message):
    X, y = _separable()
    with pytest.raises(ValueError, match=message):
        Classifier(**{"model": "snn", "epochs": 1, "settings": TINY_SNN, **options}).fit(X, y)


@pytest.mark.parametrize("kind", ["lstm", "transformer"])
def test_baselines_learn_and_standardise_on_the_training_part(kind):
    X, y = _separable(channels=4, steps=64)
    X = np.ascontiguousarray(X.transpose(0, 2, 1)) * 5 + 3  # (samples, time, channels), offset
    settings = {"downsample": 4, "layers": 1} if kind == "lstm" else {"downsample": 4, "layers": 1}
    clf = Classifier(kind, epochs=30, learning_rate=1e-2, val_fraction=0.0, batch_size=8,
                     settings=settings).fit(X, y)  # fmt: skip
    assert clf.score(X, y) >= 0.9
    assert clf.standardizer_.mean_.shape == (4,)


def test_bad_estimator_arguments():
    X, y = _separable()
    with pytest.raises(ValueError, match="unknown model"):
        Classifier("gru").fit(X, y)
    with pytest.raises(ValueError, match="unknown snn settings"):
        Classifier("snn", settings={"layers": 3}).fit(X, y)
    with pytest.raises(RuntimeError, match="not fitted"):
        Classifier("snn").predict(X)
    with pytest.raises(ValueError, match="device must be"):
        Classifier("snn", device="gpu").fit(X, y)
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            Classifier("snn", device="cuda").fit(X, y)


def test_device_auto_trains_where_torch_can():
    X, y = _separable()
    clf = Classifier("snn", epochs=2, settings=TINY_SNN, device="auto").fit(X, y)
    assert clf.predict(X).shape == y.shape


def test_model_file_round_trip_without_pickle(tmp_path):
    X, y = _separable()
    clf = Classifier("snn", epochs=3, settings=TINY_SNN, val_fraction=0.0).fit(X, y)
    path = tmp_path / "m.pt"
    spec = {"input": "spikes", "bin_ms": 20.0, "sensors": "all", "bins": 30}
    modelfile.save(path, modelfile.to_dict(clf, ["a", "b", "c"], "object", spec,
                                           ["ch%d" % i for i in range(6)]))  # fmt: skip
    torch.load(path, weights_only=True)  # loads with no arbitrary unpickling
    d, back = modelfile.load(path)
    assert d["classes"] == ["a", "b", "c"] and d["inputs"]["bin_ms"] == 20.0
    np.testing.assert_array_equal(back.predict(X), clf.predict(X))
    assert d["temperature"] == back.temperature_ == clf.temperature_
    np.testing.assert_allclose(back.predict_proba(X), clf.predict_proba(X), rtol=1e-6)
    del d["temperature"]  # a file from before calibration: each class's share of the spikes
    old = modelfile._classifier(d)
    counts = clf._outputs(torch.from_numpy(X)).sum(-1).numpy()
    share = counts / np.maximum(counts.sum(1, keepdims=True), 1e-12)
    np.testing.assert_allclose(old.predict_proba(X)[counts.sum(1) > 0], share[counts.sum(1) > 0],
                               rtol=1e-5)  # fmt: skip
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(modelfile.ModelFileError, match="junk.pt"):
        modelfile.load(tmp_path / "junk.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(modelfile.ModelFileError, match="not a neurohand-model"):
        modelfile.load(tmp_path / "other.pt")


def _saved_model(tmp_path, **changes):
    X, y = _separable()
    clf = Classifier("snn", epochs=1, settings=TINY_SNN, val_fraction=0.0).fit(X, y)
    spec = {"input": "spikes", "bin_ms": 20.0, "sensors": "all", "bins": 30}
    d = modelfile.to_dict(clf, ["a", "b", "c"], "object", spec, ["ch%d" % i for i in range(6)])
    for key, value in changes.items():
        if key in ("bin_ms", "channels"):
            d["inputs"][key] = value
        else:
            d[key] = value
    path = tmp_path / "m.pt"
    modelfile.save(path, d)
    return path


def test_a_damaged_model_file_is_refused(tmp_path):
    """4 KB zeroed inside the tensor data: torch would load it (it checks no CRC)."""
    path = _saved_model(tmp_path)
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        member = max(archive.infolist(), key=lambda m: m.file_size)
        start = member.header_offset + 30 + len(member.filename.encode()) + len(member.extra)
    size = min(4096, member.compress_size)
    data[start : start + size] = bytes(size)
    path.write_bytes(bytes(data))
    with pytest.raises(modelfile.ModelFileError, match="damaged .* fails its CRC check"):
        modelfile.load(path)
    rng = np.random.default_rng(2)
    (tmp_path / "random.pt").write_bytes(rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(modelfile.ModelFileError) as error:
        modelfile.load(tmp_path / "random.pt")
    assert "not a model file" in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize("changes, message", [
    ({"classes": ["a", "b"]}, "2 classes for 3 outputs"),
    ({"channels": ["x"] * 5}, "5 channels for 6 inputs"),
    ({"bin_ms": 0.0}, "bin width 0.0"),
    ({"bin_ms": float("nan")}, "bin width nan"),
    ({"n_inputs": 7}, "7 inputs"),
])  # fmt: skip
def test_a_model_whose_lists_do_not_fit_its_weights_is_refused(tmp_path, changes, message):
    path = _saved_model(tmp_path, **changes)
    with pytest.raises(modelfile.ModelFileError, match="inconsistent model file") as error:
        modelfile.load(path)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_input_gains_equalise_the_channels_variation():
    """The default rule gives every channel the average channel's standard deviation: a
    channel that fires all the time with a small modulation (a spindle afferent) keeps its
    modulation, where an equal mean drive would scale it down."""
    X = np.zeros((10, 3, 100), dtype=np.float32)
    X[:, 0] = 4.0
    X[:, 0, ::2] = 5.0  # fires all the time, varying by +-0.5
    X[:, 1, ::10] = 1.0  # a tenth of the bins
    g = input_gains(X).numpy()  # channel 2 never fires: gain 1
    sd = X.std(axis=(0, 2))
    np.testing.assert_allclose(sd[:2], [0.5, 0.3], rtol=1e-6)
    np.testing.assert_allclose(g, [sd.mean() / 0.5, sd.mean() / 0.3, 1.0], rtol=1e-6)
    np.testing.assert_allclose((sd * g)[:2], [sd.mean()] * 2, rtol=1e-6)
    mean_rule = input_gains(X, "mean").numpy()  # the tonic channel's modulation 27x smaller
    assert (sd * mean_rule)[1] > 20 * (sd * mean_rule)[0]
    X[:, 1] = 0.0
    X[0, 1, 0] = 1.0  # one spike in 1,000 bins: its deviation is small, its gain is not huge
    assert input_gains(X)[1] < 64.0
    X[:, 0] = 4.0  # fires all the time and never changes: nothing to scale
    assert input_gains(X)[0] == 1.0
    with pytest.raises(ValueError, match="unknown input gain rule 'max'"):
        input_gains(X, "max")


def test_the_mean_rule_equalises_the_channels_mean_drive():
    X = np.zeros((10, 3, 100), dtype=np.float32)
    X[:, 0] = 4.0  # fires all the time
    X[:, 1, ::10] = 1.0  # a tenth of the bins
    g = input_gains(X, "mean").numpy()  # channel 2 never fires: gain 1
    mean = (4.0 + 0.1 + 0.0) / 3
    np.testing.assert_allclose(g, [mean / 4.0, mean / 0.1, 1.0], rtol=1e-6)
    np.testing.assert_allclose((X.mean(axis=(0, 2)) * g)[:2], [mean, mean], rtol=1e-6)
    X[:, 1] = 0.0
    X[0, 1, 0] = 1.0  # one spike in 1,000 bins: the gain stops at the limit
    assert input_gains(X, "mean")[1] == 64.0


def test_weight_scale_scales_every_blocks_initial_weights():
    """settings weight_scale: the same draw as the default, times the scale, in every block;
    a model file written before the setting is rebuilt with 1."""
    built = {}
    for scale in (1.0, 0.5):
        torch.manual_seed(3)
        built[scale] = networks.build(
            "snn", 5, 3, networks.settings_for("snn", {"weight_scale": scale})
        )
    for full, half in zip(built[1.0].blocks, built[0.5].blocks):
        torch.testing.assert_close(half.synapse.linear.weight, 0.5 * full.synapse.linear.weight)
    assert networks.settings_for("snn")["weight_scale"] == 1.0
    assert networks.LEGACY_SETTINGS["snn"]["weight_scale"] == 1.0
    with pytest.raises(ValueError, match="weight_scale must be > 0"):
        networks.build("snn", 5, 3, networks.settings_for("snn", {"weight_scale": 0.0}))


def test_input_gain_settings_name_their_rule():
    assert networks.input_gain_rule(networks.settings_for("snn")) == "std"
    assert networks.input_gain_rule({"input_gain": True}) == "mean"  # files before the rules
    assert networks.input_gain_rule({"input_gain": False}) is None
    with pytest.raises(ValueError, match="input_gain must be false or one of std, mean"):
        networks.input_gain_rule({"input_gain": "max"})


def test_input_gain_is_folded_into_the_first_weights_and_streams():
    """The gains scale the first block's weight columns (what NIR export and a chip see),
    equal to scaling the inputs, and the streaming network uses them too."""
    torch.manual_seed(1)
    net = SpikingClassifier(6, 3, hidden=(16,), input_gain=True)
    plain = SpikingClassifier(6, 3, hidden=(16,))
    plain.load_state_dict(net.state_dict(), strict=False)
    gain = torch.tensor([0.5, 1.0, 2.0, 4.0, 8.0, 16.0])
    net.set_input_gain(gain)
    torch.testing.assert_close(net.blocks[0].synapse.weight,
                               plain.blocks[0].synapse.linear.weight * gain)  # fmt: skip
    assert net.blocks[1].synapse.input_gain is None
    x = (torch.rand(2, 6, 40) < 0.3).float()
    with torch.no_grad():
        torch.testing.assert_close(net(x), plain(x * gain[:, None]), rtol=0, atol=0)
        stepper = Stepper(net)
        chunks = [stepper.run(x[..., k : k + 7]) for k in range(0, 40, 7)]
    torch.testing.assert_close(torch.cat(chunks, dim=-1), net(x), rtol=0, atol=0)
    with pytest.raises(ValueError, match="without input_gain"):
        plain.set_input_gain(gain)


def test_input_centre_subtracts_each_input_s_mean_before_the_weights_and_streams():
    """z = W diag(g) (x - m): a bias -W diag(g) m per first-layer neuron (what NIR export
    writes), the same as feeding the centred counts, in the batch and the streaming forward."""
    torch.manual_seed(2)
    net = SpikingClassifier(6, 3, hidden=(16,), input_gain=True, input_centre=True)
    plain = SpikingClassifier(6, 3, hidden=(16,), input_gain=True)
    plain.load_state_dict(net.state_dict(), strict=False)
    gain = torch.tensor([0.5, 1.0, 2.0, 4.0, 8.0, 16.0])
    mean = torch.tensor([0.1, 0.0, 3.0, 0.25, 1.5, 0.05])
    for n in (net, plain):
        n.set_input_gain(gain)
    net.set_input_centre(mean)
    synapse = net.blocks[0].synapse
    torch.testing.assert_close(synapse.bias, -(synapse.weight @ mean))
    assert net.blocks[1].synapse.input_centre is None and net.blocks[1].synapse.bias is None
    x = (torch.rand(2, 6, 40) < 0.3).float() * 4
    with torch.no_grad():
        torch.testing.assert_close(net(x), plain(x - mean[:, None]), rtol=0, atol=1e-6)
        assert net(x).sum() != plain(x).sum()  # the centring changes what the network does
        stepper = Stepper(net)
        chunks = [stepper.run(x[..., k : k + 7]) for k in range(0, 40, 7)]
    torch.testing.assert_close(torch.cat(chunks, dim=-1), net(x), rtol=0, atol=0)
    with pytest.raises(ValueError, match="without input_centre"):
        plain.set_input_centre(mean)


def test_fit_sets_the_input_gains_from_the_training_part_and_files_keep_them(tmp_path):
    X, y = _separable()
    X[:, 5] += 3.0  # a channel that always fires
    settings = dict(TINY_SNN, early_weight=2.0)
    clf = Classifier("snn", epochs=2, settings=settings, val_fraction=0.25).fit(X, y)
    assert clf.batch_size_ == 8 and clf.settings_["input_gain"] == "std"
    gain = clf.network_.blocks[0].synapse.input_gain
    X_train = clf._split(X, y)[0]
    torch.testing.assert_close(gain, input_gains(X_train))
    tonic = X_train.copy()
    tonic[:, 5] -= 3.0  # a constant drive does not change a channel's gain
    torch.testing.assert_close(gain, input_gains(tonic))
    path = tmp_path / "m.pt"
    spec = {"input": "spikes", "bin_ms": 20.0, "sensors": "all", "bins": 30}
    d = modelfile.to_dict(clf, ["a", "b", "c"], "object", spec, ["ch%d" % i for i in range(6)])
    modelfile.save(path, d)
    _, back = modelfile.load(path)
    torch.testing.assert_close(back.network_.blocks[0].synapse.input_gain, gain)
    np.testing.assert_array_equal(back.predict(X), clf.predict(X))
    assert back.settings_["early_weight"] == 2.0  # the loss it was trained with
    # the mean counts the first block subtracts: the training part's, kept by the file
    assert clf.settings_["input_centre"] is True
    centre = clf.network_.blocks[0].synapse.input_centre
    torch.testing.assert_close(centre, torch.from_numpy(X_train.mean(axis=(0, 2))))
    torch.testing.assert_close(back.network_.blocks[0].synapse.input_centre, centre)
    # a file written before input gains, centring and the early weight loads as what it was
    d["settings"] = {k: v for k, v in d["settings"].items()
                     if k not in ("input_gain", "early_weight", "input_centre")}  # fmt: skip
    d["state_dict"] = {k: v for k, v in d["state_dict"].items()
                       if "input_gain" not in k and "input_centre" not in k}  # fmt: skip
    modelfile.save(path, d)
    _, old = modelfile.load(path)
    assert old.network_.blocks[0].synapse.input_gain is None
    assert old.network_.blocks[0].synapse.input_centre is None
    assert old.settings_["early_weight"] == 0.0 and old.settings_["input_centre"] is False


def test_plan_covers_table_one_and_the_ablation():
    runs = plan(["snn", "lstm", "transformer"], ["object", "object-pose"], ablation=True)
    assert len(runs) == 6 + 4 and len(set(runs)) == 10
    assert ("snn", "object-pose", "skin-accel") in runs


def test_split_is_stratified_and_refuses_too_few_samples():
    y = np.repeat(np.arange(4), 10)
    train, test = split(y, 0.7, seed=1)
    assert len(train) == 28 and len(test) == 12 and not set(train) & set(test)
    assert np.bincount(y[test]).tolist() == [3, 3, 3, 3]
    with pytest.raises(ValueError, match="at least 2 samples"):
        split(np.array([0, 0, 1]), 0.7, seed=0)


def test_tables_summarise_the_repeats():
    runs = [{"model": "snn", "task": "object", "sensors": "all", "accuracy": a, "seconds": 1.0}
            for a in (0.8, 0.9)]  # fmt: skip
    table1, table2 = tables(runs)
    entry = table1["snn"]["object"]
    assert entry["mean"] == pytest.approx(0.85) and entry["std"] == pytest.approx(0.05)
    assert entry["paper"]["mean"] == 0.995 and table2 == {}


def _run_snntorch(graph, x):
    from snntorch.import_nir import import_from_nir

    imported = import_from_nir(graph)
    state, out = None, []
    with torch.no_grad():
        for t in range(x.shape[-1]):
            spikes, state = imported(x[..., t], state)
            out.append(spikes)
    return torch.stack(out, dim=-1)


def test_nir_export_gives_snntorch_the_same_spikes():
    pytest.importorskip("snntorch")
    from neurohand.snn.nir_export import to_nir

    torch.manual_seed(0)
    net = SpikingClassifier(20, 5, hidden=(32, 24), input_gain=True)
    for block in net.blocks:
        block.synapse.linear.weight.data *= 3  # enough activity to compare
    net.set_input_gain(torch.rand(20) * 2)  # the graph's first weights carry the gains
    x = (torch.rand(3, 20, 80) < 0.4).float()
    centred = SpikingClassifier(20, 5, hidden=(32, 24), input_gain=True, input_centre=True)
    centred.load_state_dict(net.state_dict(), strict=False)
    centred.set_input_centre(x.mean(dim=(0, 2)))  # the first block an Affine with its bias
    with torch.no_grad():
        ours_centred = centred(x)
    theirs_centred = _run_snntorch(to_nir(centred), x)
    with torch.no_grad():
        ours = net(x)
    theirs = _run_snntorch(to_nir(net), x)
    n = len(net.blocks)  # the graph has no inter-layer delays: snnTorch runs n steps ahead
    assert ours.sum() > 20 and ours_centred.sum() > 20
    torch.testing.assert_close(ours[..., n:], theirs[..., :-n], rtol=0, atol=0)
    torch.testing.assert_close(ours_centred[..., n:], theirs_centred[..., :-n], rtol=0, atol=0)


def test_nir_export_with_delays_and_file(tmp_path):
    nir = pytest.importorskip("nir")
    from neurohand.snn.nir_export import export_nir, to_nir

    net = SpikingClassifier(4, 2, hidden=(3,))
    graph = to_nir(net, dt=0.04, delays=True)
    assert sum(isinstance(n, nir.Delay) for n in graph.nodes.values()) == 2
    lif = graph.nodes["lif0"]
    np.testing.assert_allclose(lif.tau_syn, 0.04 / 0.25)
    np.testing.assert_allclose(lif.tau_mem, 0.04 / 0.03, rtol=1e-6)
    export_nir(net, tmp_path / "net.nir")
    back = nir.read(tmp_path / "net.nir")
    np.testing.assert_allclose(back.nodes["fc0"].weight, net.blocks[0].synapse.weight.detach())


@pytest.mark.slow
def test_train_export_and_evaluate_commands(grasps, tmp_path, capsys):
    model = tmp_path / "snn.pt"
    assert main(["train", "--data", str(grasps), "--model", "snn", "--task", "object",
                 "--epochs", "2", "--out", str(model), "--no-progress", "--json"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert summary["classes"] == 2 and summary["epochs_run"] <= 2
    d, _ = modelfile.load(model)
    assert d["inputs"]["bin_ms"] == 40.0 and len(d["inputs"]["channels"]) == 97
    out = tmp_path / "snn.nir"
    assert main(["export", str(model), "--nir", str(out)]) == 0
    assert out.stat().st_size > 1000
    capsys.readouterr()

    report = tmp_path / "report" / "eval.md"
    results = tmp_path / "eval.json"
    assert main(["evaluate", "--data", str(grasps), "--models", "snn,lstm", "--tasks",
                 "object-pose", "--repeats", "2", "--epochs", "1", "--ablation",
                 "--json", str(results), "--report", str(report),
                 "--no-progress"]) == 0  # fmt: skip
    r = json.loads(results.read_text())
    assert len(r["runs"]) == 2 * (2 + 4)
    assert set(r["table2"]) == {"all", "fingertip", "skin-force", "proprio", "skin-accel"}
    assert len(r["table1"]["lstm"]["object-pose"]["values"]) == 2
    text = report.read_text()
    assert "Table I" in text and "Table II" in text and "97.14%" in text
    assert (tmp_path / "report" / "eval-confusion-snn-object-pose.png").exists()
    assert (tmp_path / "report" / "eval-training-curves.png").exists()


@pytest.mark.slow
def test_train_in_lava_dl_arithmetic(grasps, tmp_path, capsys):
    """--lava-dl: integer neurons and 8-bit weights in the model file, trained (the weights
    move off their initial values) and reloaded to the same predictions."""
    model = tmp_path / "lava.pt"
    assert main(["train", "--data", str(grasps), "--lava-dl", "--epochs", "2", "--out",
                 str(model), "--no-progress", "--json"]) == 0  # fmt: skip
    capsys.readouterr()
    d, clf = modelfile.load(model)
    assert d["settings"]["fixed_point"] and d["settings"]["quantize_weights"]
    assert d["settings"]["input_centre"] is False  # lava-dl's Dense block has no bias
    assert clf.network_.blocks[0].synapse.bias is None
    block = clf.network_.blocks[1]
    assert block.neuron.fixed_point and block.synapse.quantize
    torch.manual_seed(d["training"]["seed"])  # the initial weights of that seed
    fresh = SpikingClassifier(97, 2, input_gain=True)
    assert not torch.equal(fresh.blocks[1].synapse.linear.weight, block.synapse.linear.weight)
    X = Source(grasps).spikes("object", bin_ms=40.0).X[:4]
    np.testing.assert_array_equal(modelfile.load(model)[1].predict(X), clf.predict(X))
    assert main(["train", "--data", str(grasps), "--lava-dl", "--model", "lstm", "--out",
                 str(tmp_path / "x.pt"), "--no-progress"]) == 2  # fmt: skip
    assert "--lava-dl is for the SNN" in capsys.readouterr().err


def test_encode_then_train_from_the_spike_file(grasps, tmp_path, capsys):
    spikes = tmp_path / "spikes.npz"
    assert main(["encode", "--data", str(grasps), "--out", str(spikes), "--workers", "1",
                 "--no-progress"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["channels"] == 111
    model = tmp_path / "lstm.pt"
    assert main(["train", "--data", str(spikes), "--model", "lstm", "--task", "object-pose",
                 "--epochs", "1", "--out", str(model), "--no-progress"]) == 0  # fmt: skip
    d, _ = modelfile.load(model)
    assert d["inputs"]["input"] == "spikes-time-major"
    assert d["n_classes"] == 6 and d["classes"][0] == "banana/lateral_front"  # the classes present
    # sensor dropout: the live sources' channels by default, another's by name; recorded
    model = tmp_path / "snn.pt"
    for sources, silenced in ((None, ["skin", "optoforce"]), ("proprio", ["proprio"])):
        extra = ["--dropout-sources", sources] if sources else []
        assert main(["train", "--data", str(spikes), "--epochs", "1", "--out", str(model),
                     "--sensor-dropout", "0.3", "--no-progress", *extra]) == 0  # fmt: skip
        d, _ = modelfile.load(model)
        assert d["training"]["sensor_dropout"] == 0.3
        names = d["inputs"]["channels"]
        by_source = [{names[k].split(".")[0] for k in c} for c in d["training"]["dropout_inputs"]]
        expected = {"skin": {"cell%d" % i for i in range(1, 8)},
                    "optoforce": {"thumb", "index", "middle", "ring"},
                    "proprio": {"stretch%d" % i for i in range(5)}}  # fmt: skip
        assert by_source == [expected[s] for s in silenced]
    assert main(["train", "--data", str(spikes), "--out", str(model), "--sensor-dropout", "0.3",
                 "--dropout-sources", "palm", "--no-progress"]) == 2  # fmt: skip
    assert "no inputs of source 'palm'" in capsys.readouterr().err
    scaled = tmp_path / "scaled.pt"
    assert main(["train", "--data", str(spikes), "--epochs", "1", "--out", str(scaled),
                 "--weight-scale", "0.5", "--no-progress"]) == 0  # fmt: skip
    assert modelfile.load(scaled)[0]["settings"]["weight_scale"] == 0.5
    # fine-tuning: a no-skin model from the full one's weights and settings
    tuned = tmp_path / "no-skin.pt"
    assert main(["train", "--data", str(spikes), "--init", str(model), "--sensors", "no-skin",
                 "--epochs", "1", "--out", str(tuned), "--no-progress"]) == 0  # fmt: skip
    full, _ = modelfile.load(model)
    d, _ = modelfile.load(tuned)
    assert set(d["inputs"]["channels"]) < set(full["inputs"]["channels"])
    assert d["settings"] == full["settings"] and d["classes"] == full["classes"]
    for argv, message in (
        (["--init", str(tmp_path / "lstm.pt")], "is a lstm model, not an SNN"),
        (["--init", str(model), "--model", "lstm"], "--init fine-tunes an SNN"),
        (["--init", str(model), "--early-weight", "4"], "leave out --lava-dl"),
        (["--init", str(model), "--task", "object-pose"], "classes are not the --init model's"),
        (["--init", str(tuned)], "the --init model has no input cell1"),
        (["--init", str(model), "--bin-ms", "40"], "binned at 40"),
    ):
        assert main(["train", "--data", str(spikes), "--out", str(tmp_path / "x.pt"),
                     "--no-progress", *argv]) == 2  # fmt: skip
        assert message in capsys.readouterr().err, message


@pytest.mark.parametrize("argv, message", [
    (["train", "--data", "/nonexistent", "--out", "m.pt"], "no such"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--epochs", "0"], "--epochs"),
    (["export", "/nonexistent.pt", "--nir", "x.nir"], "no such file"),
    (["evaluate", "--data", "/nonexistent", "--repeats", "0"], "--repeats"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--lr", "inf"], "--lr must be"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--lr", "nan"], "--lr must be"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--bin-ms", "1e9"], "--bin-ms must"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--bin-ms", "0.001"], "--bin-ms must"),
    (["encode", "--data", "/nonexistent", "--out", "s.npz", "--bin-ms", "inf"], "--bin-ms must"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--sensor-dropout", "1"],
     "--sensor-dropout must be in [0, 1)"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--dropout-sources", "skin"],
     "--dropout-sources needs --sensor-dropout"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--model", "lstm",
      "--sensor-dropout", "0.2"], "--sensor-dropout is for the SNN"),
    (["demo", "--sensor-dropout", "-0.1"], "--sensor-dropout must be in [0, 1)"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--weight-scale", "0"],
     "--weight-scale must be a positive"),
    (["train", "--data", "/nonexistent", "--out", "m.pt", "--model", "lstm",
      "--weight-scale", "0.5"], "--weight-scale is for the SNN"),
])  # fmt: skip
def test_user_mistakes_are_one_clear_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_export_refuses_a_baseline_model(tmp_path, capsys):
    X, y = _separable(channels=4, steps=16)
    clf = Classifier("lstm", epochs=1, val_fraction=0.0).fit(X.transpose(0, 2, 1), y)
    path = tmp_path / "lstm.pt"
    modelfile.save(path, modelfile.to_dict(clf, ["a", "b", "c"], "object", {"input": "raw"},
                                           ["c%d" % i for i in range(4)]))  # fmt: skip
    assert main(["export", str(path), "--nir", str(tmp_path / "x.nir")]) == 2
    assert "only spiking models" in capsys.readouterr().err


def test_bench_snn_json(capsys):
    assert main(["bench", "snn", "--json", "--batch", "2", "--steps", "20", "--repeats",
                 "1"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    for key in ("fused_sample_steps_per_s", "torch_loop_sample_steps_per_s",
                "speedup_vs_torch_loop", "lava_dl_sample_steps_per_s",
                "lava_dl_cost_vs_fused"):  # fmt: skip
        assert result[key] > 0
    if result["snntorch_sample_steps_per_s"] is not None:
        assert result["speedup_vs_snntorch"] > 0


def test_a_file_that_is_not_a_spike_tensor_and_a_single_class(tmp_path, capsys):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert main(["train", "--data", str(text), "--out", str(tmp_path / "m.pt")]) == 2
    assert "not a spike-tensor file" in capsys.readouterr().err
    X, y = _separable()
    with pytest.raises(ValueError, match="at least two classes"):
        Classifier("snn").fit(X, np.zeros_like(y))


def test_inputs_without_a_spike_are_a_clear_error(tensor, tmp_path, capsys):
    """Data whose streams this hand's encoders do not read (another hand's recordings)
    would train on silence: an error instead of a chance-level model."""
    silent = SpikeTensor(np.zeros_like(tensor.spikes), tensor.lengths, 20.0, tensor.channels,
                         tensor.groups, tensor.label_sets, tensor.labels)  # fmt: skip
    save_spikes(tmp_path / "silent.npz", silent)
    assert main(["train", "--data", str(tmp_path / "silent.npz"), "--out",
                 str(tmp_path / "m.pt"), "--no-progress"]) == 2  # fmt: skip
    assert "no spikes in its all channels" in capsys.readouterr().err
    assert not (tmp_path / "m.pt").exists()


def test_outputs_are_checked_before_any_work(tmp_path, capsys):
    missing = tmp_path / "nowhere" / "m.pt"
    assert main(["train", "--data", str(tmp_path), "--out", str(missing)]) == 2
    assert "no folder" in capsys.readouterr().err
    assert main(["train", "--data", str(tmp_path / "typo"), "--out", str(tmp_path / "m.pt")]) == 2
    assert "no such file or dataset folder" in capsys.readouterr().err


@pytest.mark.parametrize("meta, message", [
    ([1, 2], "JSON object"),
    ({"bin_ms": "fast"}, "bin_ms"),
    ({"label_sets": ["a"]}, "label_sets"),
])  # fmt: skip
def test_malformed_spike_tensor_meta_is_a_clear_error(tensor, tmp_path, meta, message):
    path = tmp_path / "s.npz"
    save_spikes(path, tensor)
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    base = json.loads(bytes(arrays["meta"]).decode())
    new = meta if isinstance(meta, list) else dict(base, **meta)
    arrays["meta"] = np.frombuffer(json.dumps(new).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    with pytest.raises(DatasetError, match=message):
        load_spikes(path)


@pytest.mark.parametrize("argv", [["bench", "snn", "--repeats", "0"],
                                  ["bench", "live", "--seconds", "0.01"]])  # fmt: skip
def test_bench_options_out_of_range(argv, capsys):
    assert main(argv) == 2
    assert "must" in capsys.readouterr().err
