"""neurohand test: a trained model scored on other data, with clear errors when the data's
channels or classes are not the model's."""

import json

import numpy as np
import pytest

from neurohand.cli import main
from neurohand.dataset.spikes import SpikeTensor, load_spikes, save_spikes

pytestmark = pytest.mark.slow  # its data fixture simulates and trains three models


def _simulate(out, objects, trials=3):
    assert main(["simulate", "grasp", "--out", str(out), "--objects", objects,
                 "--trials-per-pose", str(trials), "--no-progress"]) == 0  # fmt: skip
    return out


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Two small simulated datasets (mug and banana; mug and orange), the first's spike
    tensor, and an SNN and an LSTM trained for an epoch on the first."""
    root = tmp_path_factory.mktemp("scoring")
    train = _simulate(root / "train", "mug,banana")
    other = _simulate(root / "other", "mug,orange", trials=2)
    spikes = root / "train.npz"
    assert main(["encode", "--data", str(train), "--out", str(spikes), "--bin-ms", "40",
                 "--workers", "1", "--no-progress"]) == 0  # fmt: skip
    models = {}
    for kind in ("snn", "lstm"):
        models[kind] = root / ("%s.pt" % kind)
        assert main(["train", "--data", str(train), "--model", kind, "--epochs", "1",
                     "--out", str(models[kind]), "--no-progress"]) == 0  # fmt: skip
    return {"train": train, "other": other, "spikes": spikes, "models": models, "root": root}


@pytest.mark.parametrize("kind", ["snn", "lstm"])
def test_a_model_is_scored_on_a_dataset_folder(data, kind, capsys):
    capsys.readouterr()
    assert main(["test", "--model", str(data["models"][kind]), "--data", str(data["train"]),
                 "--json"]) == 0  # fmt: skip
    r = json.loads(capsys.readouterr().out)
    assert r["samples"] == 18 and sorted(r["classes"]) == ["banana", "mug"]
    confusion = np.array(r["confusion"])
    assert confusion.sum() == 18 and confusion.sum(axis=1).tolist() == [9, 9]
    assert r["accuracy"] == pytest.approx(np.trace(confusion) / 18)
    assert set(r["recall"]) == {"mug", "banana"}
    mug = r["classes"].index("mug")
    assert r["recall"]["mug"] == pytest.approx(confusion[mug, mug] / 9)
    right = sum(p["true"] == p["predicted"] for p in r["predictions"])
    assert right == np.trace(confusion)


def test_the_snn_is_scored_on_a_spike_tensor_with_a_report(data, capsys):
    report = data["root"] / "out" / "test.md"
    assert main(["test", "--model", str(data["models"]["snn"]), "--data", str(data["spikes"]),
                 "--report", str(report)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "accuracy" in out and "mug" in out
    assert "Accuracy: **" in report.read_text()
    assert (report.parent / "test-confusion.png").stat().st_size > 1000


def test_data_with_fewer_classes_is_scored_and_unknown_ones_are_refused(data, capsys):
    t = load_spikes(data["spikes"])
    mugs = t.labels["object"] == t.label_sets["object"].index("mug")
    only_mugs = SpikeTensor(t.spikes[mugs], t.lengths[mugs], t.bin_ms, t.channels, t.groups,
                            t.label_sets, {k: v[mugs] for k, v in t.labels.items()})  # fmt: skip
    save_spikes(data["root"] / "mugs.npz", only_mugs)
    assert main(["test", "--model", str(data["models"]["snn"]), "--data",
                 str(data["root"] / "mugs.npz"), "--json"]) == 0  # fmt: skip
    r = json.loads(capsys.readouterr().out)
    assert r["samples"] == 9 and list(r["recall"]) == ["mug"]
    assert main(["test", "--model", str(data["models"]["snn"]), "--data",
                 str(data["other"])]) == 2  # fmt: skip
    assert "labels the model does not know: orange" in capsys.readouterr().err


def test_data_with_other_channels_is_a_clear_error(data, capsys):
    t = load_spikes(data["spikes"])
    keep = [i for i, g in enumerate(t.groups) if g != "proprio"]
    fewer = SpikeTensor(t.spikes[:, keep], t.lengths, t.bin_ms, [t.channels[i] for i in keep],
                        [t.groups[i] for i in keep], t.label_sets, t.labels)  # fmt: skip
    save_spikes(data["root"] / "fewer.npz", fewer)
    assert main(["test", "--model", str(data["models"]["snn"]), "--data",
                 str(data["root"] / "fewer.npz")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "lacks 10 of the model's (stretch0.Ia" in err and "Traceback" not in err
    assert main(["test", "--model", str(data["models"]["lstm"]), "--data",
                 str(data["spikes"])]) == 2  # fmt: skip
    assert "trained on raw inputs, the data gives spikes-time-major" in capsys.readouterr().err


def test_bad_model_or_data_paths(data, tmp_path, capsys):
    assert main(["test", "--model", str(tmp_path / "none.pt"), "--data",
                 str(data["train"])]) == 2  # fmt: skip
    assert "no such file" in capsys.readouterr().err
    assert main(["test", "--model", str(data["models"]["snn"]), "--data",
                 str(tmp_path / "none.npz")]) == 2  # fmt: skip
    assert "no such file" in capsys.readouterr().err
