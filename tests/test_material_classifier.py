"""The thermal material experiment: features (thermoreceptor and differentiator MISI), the
linear SVM evaluation, and `neurohand material` on simulated and hand-made recordings."""

import json

import numpy as np
import pytest

from neurohand.cli import main
from neurohand.dataset import DatasetWriter, Stream, Trial
from neurohand.dataset.labels import PAPER_LABEL_SETS
from neurohand.training import material


def _skin_trial(temperature_of_t, duration_s=10.0, cells=(1, 2), force=None, label="wood"):
    t = np.arange(0, duration_s, 0.004)
    rows_t, rows_v, rows_s = [], [], []
    for cell in cells:
        temps = temperature_of_t(t)
        values = [temps, temps + 0.05]
        units = ["C", "C"]
        channels = ["temp0", "temp1"]
        if force is not None:
            values = [np.full_like(t, force[cell])] + values
            units = ["N"] + units
            channels = ["force0"] + channels
        rows_t.append(t)
        rows_v.append(np.column_stack(values))
        rows_s.append(np.full(len(t), cell))
    order = np.argsort(np.concatenate(rows_t), kind="stable")
    skin = Stream(np.concatenate(rows_t)[order], np.concatenate(rows_v)[order], channels,
                  units, 250.0, event_driven=True, source=np.concatenate(rows_s)[order],
                  sources=list(cells))  # fmt: skip
    return Trial(labels={"material": label}, streams={"skin": skin})


def test_a_cool_steady_palm_gives_ongoing_thermoreceptor_firing_and_a_silent_differentiator():
    features = material.trial_features(_skin_trial(lambda t: np.full_like(t, 25.0)))
    # 25 C: I = 3.1 mV/ms, 17 spikes/s (encoders/currents.py): intervals near 58 ms
    assert features.thermo_misi_ms == pytest.approx(1000 / 17, rel=0.15)
    assert features.channels == 4 and features.differentiator_spikes <= 4
    assert features.differentiator_misi_ms == pytest.approx(10_000, rel=0.01)  # censored
    assert features.silent_differentiator_channels == 4


def test_warmer_contact_shortens_the_intervals():
    cool = material.trial_features(_skin_trial(lambda t: np.full_like(t, 30.0)))
    warm = material.trial_features(_skin_trial(lambda t: 30 + 15 * (1 - np.exp(-t / 2))))
    assert warm.thermo_misi_ms < 0.7 * cool.thermo_misi_ms


def test_only_cells_in_contact_count():
    trial = _skin_trial(lambda t: np.full_like(t, 30.0), cells=(1, 2, 3),
                        force={1: 2.0, 2: 0.0, 3: 1.0})  # fmt: skip
    assert len(material.temperature_channels(trial)) == 4  # cells 1 and 3, two sensors each
    no_contact = _skin_trial(lambda t: np.full_like(t, 30.0), force={1: 0.0, 2: 0.0})
    assert len(material.temperature_channels(no_contact)) == 4  # then every cell


def test_misi_of_fewer_than_two_spikes_is_the_duration():
    assert material._misi(np.array([]), 500.0) == (500.0, True)
    assert material._misi(np.array([3.0]), 500.0) == (500.0, True)
    assert material._misi(np.array([3.0, 13.0, 33.0]), 500.0) == (15.0, False)


def test_evaluate_on_separable_and_inseparable_features():
    rng = np.random.default_rng(0)
    materials = ["wood", "iron", "PVC"]
    labels = [m for m in materials for _ in range(10)]
    centres = {"wood": 30.0, "iron": 10.0, "PVC": 60.0}
    separable = [[centres[m] * (1 + 0.02 * rng.standard_normal())] for m in labels]
    result = material.evaluate(separable, labels, materials)
    assert result["mean"] == 1.0 and len(result["per_split"]) == 5
    assert sum(sum(row.values()) for row in result["confusion"].values()) == 5 * 9
    same = [[20.0 * (1 + 0.02 * rng.standard_normal())] for _ in labels]
    assert material.evaluate(same, labels, materials)["mean"] < 0.7


@pytest.fixture(scope="module")
def material_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("materials")
    assert main(["simulate", "material", "--out", str(out), "--trials", "3",
                 "--no-progress"]) == 0  # fmt: skip
    return out


@pytest.mark.slow
def test_material_command_json_and_plot(material_dataset, tmp_path, capsys):
    out_json, out_png = tmp_path / "m.json", tmp_path / "m.png"
    assert main(["material", "--data", str(material_dataset), "--json", str(out_json),
                 "--plot", str(out_png), "--no-progress"]) == 0  # fmt: skip
    result = json.loads(out_json.read_text())
    for key in ("accuracy_with_differentiator", "accuracy_without_differentiator"):
        confusion = result[key]["confusion"]
        assert set(confusion) == {"wood", "iron", "PVC", "LDPE"}
        # 5 splits x 4 test trials (30 % of 12), each counted once; the mean accuracy is
        # the confusion matrix's diagonal share, split by split
        total = sum(sum(row.values()) for row in confusion.values())
        correct = sum(confusion[m][m] for m in confusion)
        assert total == 5 * 4 and len(result[key]["per_split"]) == 5
        assert result[key]["mean"] == pytest.approx(correct / total)
    assert result["n_trials"] == 12 and len(result["trials"]) == 12
    assert out_png.stat().st_size > 10_000
    assert "accuracy_with_differentiator" in capsys.readouterr().out


def test_material_command_on_a_recording_without_force_channels(tmp_path, capsys):
    # A lab's own recording: skin temperatures only, written in the dataset format.
    streams = _skin_trial(lambda t: t).streams["skin"].describe()
    with DatasetWriter(tmp_path / "rec", "recorded", PAPER_LABEL_SETS, {"skin": streams},
                       {"name": "a lab"}) as writer:  # fmt: skip
        for k, (name, level) in enumerate([("wood", 33), ("iron", 44)] * 3):
            writer.add(_skin_trial(lambda t, lv=level, k=k: lv + 0.1 * k + 0 * t, label=name))
    assert main(["material", "--data", str(tmp_path / "rec"), "--json", "-",
                 "--no-progress"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert result["materials"] == ["wood", "iron"]
    assert result["accuracy_without_differentiator"]["mean"] == 1.0


def test_material_command_errors_are_one_line(tmp_path, capsys):
    assert main(["material", "--data", str(tmp_path / "none")]) == 2
    assert "no such dataset" in capsys.readouterr().err
    grasp = tmp_path / "grasp"
    assert main(["simulate", "grasp", "--out", str(grasp), "--trials-per-pose", "1",
                 "--objects", "mug", "--no-progress"]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["material", "--data", str(grasp), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "at least two materials" in err and err.count("\n") == 1
