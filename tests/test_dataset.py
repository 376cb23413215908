"""The dataset format (round trip, atomic writes, the loader's validation), the `dataset`
commands, and the iCub importer on the real recordings and on crafted malformed files."""

import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from neurohand.cli import main
from neurohand.dataset import (
    DatasetError,
    DatasetWriter,
    Stream,
    Trial,
    open_dataset,
    read_trial,
    write_trial,
)
from neurohand.dataset.labels import PAPER_LABEL_SETS
from neurohand.importers import icub

# The real iCub recordings are not ours to ship: NEUROHAND_ICUB_DATA names a copy (the CI
# machine's is set in .ci/run), else the workplace's shared folder beside the checkout.
ICUB = Path(os.environ.get("NEUROHAND_ICUB_DATA", ROOT.parent / "shared" / "data" / "icub_grasp"))
needs_icub = pytest.mark.skipif(
    not (ICUB / "iCubGraspDataset").is_dir(), reason="the iCub grasp dataset is not in " + str(ICUB)
)


def _trial(labels=None, seed=0):
    """A trial with every kind of stream: regular float32, float64, integer, empty, and an
    event-driven one interleaving several sources."""
    rng = np.random.default_rng(seed)
    t_tip = np.arange(35) / 350.0
    t_skin = np.sort(rng.uniform(0, 0.1, 40))
    streams = {
        "fingertip": Stream(
            t=t_tip,
            values=rng.normal(size=(35, 12)).astype(np.float32),
            channels=["f%d.%s" % (i // 3, "xyz"[i % 3]) for i in range(12)],
            units=["N"] * 12,
            rate_hz=350.0,
        ),
        "skin": Stream(
            t=t_skin,
            values=rng.normal(size=(40, 8)),
            channels=["fx", "fy", "fz", "ax", "ay", "az", "t0", "t1"],
            units=["N"] * 3 + ["g"] * 3 + ["C"] * 2,
            rate_hz=250.0,
            event_driven=True,
            source=rng.integers(0, 5, 40).astype(np.int32),
        ),
        "stretch": Stream(
            t=np.arange(15) / 150.0,
            values=rng.integers(-100, 100, (15, 10)).astype(np.int16),
            channels=["s%d.%s" % (i // 2, ("angle", "stretch")[i % 2]) for i in range(10)],
            units=["deg", "mm"] * 5,
            rate_hz=150.0,
        ),
        "silent": Stream(
            t=np.zeros(0), values=np.zeros((0, 2)), channels=["a", "b"], units=["V"] * 2, rate_hz=1
        ),
    }
    labels = labels or {"object": "mug", "pose": "top", "object_pose": "mug/top"}
    return Trial(labels=labels, streams=streams, meta={"seed": seed, "generator": "test"})


def _streams():
    return {name: s.describe() for name, s in _trial().streams.items()}


LABELS = [
    {"object": "mug", "pose": "top", "object_pose": "mug/top", "material": "wood"},
    {"object": "pear", "pose": "top", "object_pose": "pear/top", "material": None},
    {"object": "mug", "pose": "lateral_front", "object_pose": "mug/lateral_front",
     "material": "iron"},
]  # fmt: skip


@pytest.fixture
def dataset_dir(tmp_path):
    path = tmp_path / "ds"
    with DatasetWriter(path, "test", PAPER_LABEL_SETS, _streams(), {"by": "test"}) as writer:
        for seed, labels in enumerate(LABELS):
            writer.add(_trial(labels, seed))
    return path


def _assert_same_trial(a, b):
    assert a.labels == b.labels
    assert set(a.streams) == set(b.streams)
    for name, s in a.streams.items():
        r = b.streams[name]
        assert r.describe() == s.describe()
        assert r.values.dtype == s.values.dtype
        np.testing.assert_array_equal(r.t, s.t)
        np.testing.assert_array_equal(r.values, s.values)
        if s.source is None:
            assert r.source is None
        else:
            np.testing.assert_array_equal(r.source, s.source)


# -- the format -------------------------------------------------------------------------


def test_round_trip_of_every_stream_kind(tmp_path):
    trial = _trial()
    write_trial(tmp_path / "t.npz", trial)
    back = read_trial(tmp_path / "t.npz", PAPER_LABEL_SETS)
    _assert_same_trial(trial, back)
    assert back.meta["seed"] == 0 and back.meta["generator"] == "test"
    assert back.streams["skin"].event_driven and back.streams["skin"].source.dtype == np.int32
    assert back.duration_s == pytest.approx(max(trial.streams["skin"].t[-1], 34 / 350))


def test_dataset_round_trip(dataset_dir):
    dataset = open_dataset(dataset_dir)
    assert len(dataset) == 3
    for seed, (labels, trial) in enumerate(zip(LABELS, dataset)):
        _assert_same_trial(_trial(labels, seed), trial)
    mug, pear = (PAPER_LABEL_SETS["object"].index(n) for n in ("mug", "pear"))
    assert dataset.label_ids("object") == [mug, pear, mug]


def test_writing_leaves_no_temporary_files(dataset_dir):
    names = sorted(os.listdir(dataset_dir))
    assert names == ["manifest.json", "trial-00001.npz", "trial-00002.npz", "trial-00003.npz"]


def _boom(*args, **kwargs):
    raise OSError(28, "No space left on device")


def test_a_crash_while_writing_a_trial_leaves_no_trial_and_no_entry(tmp_path, monkeypatch):
    path = tmp_path / "ds"
    with pytest.raises(OSError):
        with DatasetWriter(path, "test", PAPER_LABEL_SETS, _streams(), {}) as writer:
            writer.add(_trial(LABELS[0], 0))
            monkeypatch.setattr(np, "savez_compressed", _boom)
            writer.add(_trial(LABELS[1], 1))
    monkeypatch.undo()
    assert sorted(os.listdir(path)) == ["manifest.json", "trial-00001.npz"]
    dataset = open_dataset(path)
    assert [e["file"] for e in dataset.entries] == ["trial-00001.npz"]
    _assert_same_trial(_trial(LABELS[0], 0), dataset.load(0))


def test_a_crash_while_writing_the_manifest_keeps_the_old_one(dataset_dir, monkeypatch):
    before = (dataset_dir / "manifest.json").read_bytes()
    writer = DatasetWriter(dataset_dir, "test", PAPER_LABEL_SETS, _streams(), {})
    monkeypatch.setattr(json, "dump", _boom)
    with pytest.raises(OSError):
        writer.close()
    monkeypatch.undo()
    assert (dataset_dir / "manifest.json").read_bytes() == before
    assert not [n for n in os.listdir(dataset_dir) if n.endswith(".tmp")]


# -- the loader's validation: every damage is a DatasetError naming the file -------------


def _raw_trial(path, meta, arrays):
    """A trial file written by hand, to break one rule at a time."""
    meta_bytes = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(path, meta=meta_bytes, **arrays)


def _meta(**changes):
    meta = {
        "format": "neurohand-trial",
        "version": 1,
        "labels": {"object": "mug"},
        "streams": {"s": {"channels": ["a", "b"], "units": ["N", "N"], "rate_hz": 10.0}},
    }
    meta.update(changes)
    return meta


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _garbage(path):
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes())


def _no_meta(path):
    np.savez(path, **{"s.t": np.zeros(3), "s.values": np.zeros((3, 2))})


def _wrong_format(path):
    _raw_trial(
        path, _meta(format="other-format"), {"s.t": np.zeros(1), "s.values": np.zeros((1, 2))}
    )


def _wrong_version(path):
    _raw_trial(path, _meta(version=2), {"s.t": np.zeros(1), "s.values": np.zeros((1, 2))})


def _shape_mismatch(path):
    _raw_trial(path, _meta(), {"s.t": np.arange(4.0), "s.values": np.zeros((4, 3))})


def _times_backwards(path):
    _raw_trial(path, _meta(), {"s.t": np.array([0.0, 0.2, 0.1]), "s.values": np.zeros((3, 2))})


def _nan_values(path):
    values = np.zeros((100, 2))
    values[40:90, 0] = np.nan  # 50 NaN samples, as a dropped-out DAQ might write
    _raw_trial(path, _meta(), {"s.t": np.arange(100.0) / 10, "s.values": values})


def _infinite_values(path):
    values = np.zeros((3, 2))
    values[1, 1] = np.inf
    _raw_trial(path, _meta(), {"s.t": np.arange(3.0), "s.values": values})


def _nan_time(path):
    _raw_trial(path, _meta(), {"s.t": np.array([0.0, np.nan, 0.2]), "s.values": np.zeros((3, 2))})


def _huge_span(path):
    _raw_trial(path, _meta(), {"s.t": np.array([0.0, 1.0, 1e9]), "s.values": np.zeros((3, 2))})


def _missing_array(path):
    _raw_trial(path, _meta(), {"s.t": np.arange(3.0)})


def _unknown_label(path):
    t, v = np.arange(3.0), np.zeros((3, 2))
    _raw_trial(path, _meta(labels={"object": "teapot"}), {"s.t": t, "s.values": v})


def _bare_npy(path):
    with open(path, "wb") as f:
        np.save(f, np.arange(10))


def _damaged_zip_header(path):
    """A central directory entry claiming an unknown compression method: zipfile raises
    NotImplementedError, not BadZipFile."""
    data = bytearray(path.read_bytes())
    at = data.index(b"PK\x01\x02")
    data[at + 10 : at + 12] = (99).to_bytes(2, "little")
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    "damage, message",
    [
        (_truncate, "not a readable trial"),
        (_garbage, "not a readable trial"),
        (_no_meta, "no readable meta record"),
        (_wrong_format, "not a neurohand-trial file"),
        (_wrong_version, "trial format version 2"),
        (_shape_mismatch, "values of shape (4, 3), expected (4, 2)"),
        (_times_backwards, "times go backwards"),
        (_nan_values, "values: 50 NaN or infinite (first in row 40)"),
        (_infinite_values, "values: 1 NaN or infinite (first in row 1)"),
        (_nan_time, "times: 1 NaN or infinite (first in row 1)"),
        (_huge_span, "spans 1e+09 s; a trial may span at most 3600 s"),
        (_missing_array, "has no array"),
        (_unknown_label, "unknown object label 'teapot'"),
        (_bare_npy, "not an archive"),
        (_damaged_zip_header, "not a readable trial"),
    ],
)
def test_damaged_trial_files(tmp_path, damage, message):
    path = tmp_path / "trial-00001.npz"
    write_trial(path, _trial())
    damage(path)
    with pytest.raises(DatasetError) as error:
        read_trial(path, PAPER_LABEL_SETS)
    assert str(path) in str(error.value) and message in str(error.value)


def test_missing_trial_file(dataset_dir):
    dataset = open_dataset(dataset_dir)
    (dataset_dir / "trial-00002.npz").unlink()
    with pytest.raises(DatasetError, match="trial-00002.npz: no such trial file"):
        dataset.load(1)


def test_trial_labels_must_match_the_manifest(dataset_dir):
    write_trial(dataset_dir / "trial-00002.npz", _trial(LABELS[0], 1))
    with pytest.raises(DatasetError, match="trial-00002.npz: labels .* differ"):
        open_dataset(dataset_dir).load(1)


def _edit_manifest(path, edit):
    manifest = json.loads((path / "manifest.json").read_text())
    edit(manifest)
    (path / "manifest.json").write_text(json.dumps(manifest))


def test_unknown_label_in_the_manifest(dataset_dir):
    _edit_manifest(dataset_dir, lambda m: m["trials"][2]["labels"].update(object="teapot"))
    with pytest.raises(DatasetError) as error:
        open_dataset(dataset_dir)
    assert str(dataset_dir / "manifest.json") in str(error.value)
    assert "trial-00003.npz has unknown object label 'teapot'" in str(error.value)


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "no such dataset (no manifest.json)"),
        (b'{"format": "neurohand-dataset", "trials": [', "manifest.json: not readable JSON"),
        (b"\xff\xfe garbage", "manifest.json: not readable JSON"),
        (b'{"format": "something-else"}', "manifest.json: not a neurohand-dataset manifest"),
        (b'{"format": "neurohand-dataset", "version": 9}', "dataset format version 9"),
        (b'{"format": "neurohand-dataset", "version": 1}', "manifest.label_sets is missing"),
        (b'{"format": "neurohand-dataset", "version": "1"}', "version '1' (this neurohand reads"),
    ],
)
def test_missing_or_garbled_manifest(dataset_dir, content, message):
    if content is None:
        (dataset_dir / "manifest.json").unlink()
    else:
        (dataset_dir / "manifest.json").write_bytes(content)
    with pytest.raises(DatasetError) as error:
        open_dataset(dataset_dir)
    assert str(dataset_dir) in str(error.value) and message in str(error.value)


# -- neurohand dataset info | check ---------------------------------------------------------


def test_dataset_info_json(dataset_dir, capsys):
    assert main(["dataset", "info", str(dataset_dir), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_trials"] == 3
    assert info["n_classes_object"] == 2  # mug, pear
    assert info["n_classes_object_pose"] == 3
    assert info["n_materials"] == 2  # wood, iron; one trial has none
    assert info["trials_per_label"]["object"] == {"mug": 2, "pear": 1}
    assert info["modalities"]["fingertip"]["channels"] == 12
    assert info["modalities"]["fingertip"]["rate_hz"] == 350.0
    assert info["modalities"]["stretch"]["channels"] == 10
    assert info["modalities"]["skin"]["event_driven"] is True


def test_dataset_info_text(dataset_dir, capsys):
    assert main(["dataset", "info", str(dataset_dir)]) == 0
    out = capsys.readouterr().out
    assert "3 trials" in out and "mug 2, pear 1" in out and "fingertip" in out


def test_dataset_check_good(dataset_dir, capsys):
    assert main(["dataset", "check", str(dataset_dir), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "all 3 trials read and valid" in out and "fingertip 105" in out


def _one_line_error(capsys, *names):
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for name in names:
        assert name in err
    return err


def test_dataset_check_corrupted(dataset_dir, capsys):
    _truncate(dataset_dir / "trial-00002.npz")
    assert main(["dataset", "check", str(dataset_dir), "--no-progress"]) == 2
    _one_line_error(capsys, "neurohand dataset: error:", "trial-00002.npz", "not a readable trial")


def test_dataset_check_stream_not_in_manifest(dataset_dir, capsys):
    _edit_manifest(dataset_dir, lambda m: m["streams"]["stretch"].update(channels=["x"]))
    assert main(["dataset", "check", str(dataset_dir), "--no-progress"]) == 2
    _one_line_error(capsys, "trial-00001.npz", "stream 'stretch' has channels")


def test_dataset_check_notes_unlisted_trial_files(dataset_dir, capsys):
    write_trial(dataset_dir / "trial-00004.npz", _trial())
    assert main(["dataset", "check", str(dataset_dir), "--no-progress"]) == 0
    assert "1 trial files are not in the manifest" in capsys.readouterr().out


@pytest.mark.parametrize("action", ["info", "check"])
def test_dataset_commands_on_a_folder_without_dataset(tmp_path, capsys, action):
    assert main(["dataset", action, str(tmp_path / "nothing")]) == 2
    _one_line_error(capsys, "no such dataset")


# -- the iCub importer ---------------------------------------------------------------------

ICUB_TRIALS = {
    "empty_vitamin_water": 20, "med_vitamin_water": 20, "full_vitamin_water": 20,
    "empty_coke": 21, "med_coke": 20, "blue_bear": 20, "monkey_toy": 20, "book": 20,
    "lotion": 20, "none": 22,
}  # fmt: skip


@pytest.fixture(scope="module")
def icub_dataset(tmp_path_factory):
    """The whole dataset imported once through the command (under a second)."""
    if not (ICUB / "iCubGraspDataset").is_dir():
        pytest.skip("the iCub grasp dataset is not in " + str(ICUB))
    out = tmp_path_factory.mktemp("icub") / "ds"
    assert main(["import", "icub", str(ICUB), "--out", str(out), "--no-progress"]) == 0
    return out


def test_icub_import_objects_and_trials(icub_dataset):
    dataset = open_dataset(icub_dataset)
    info = dataset.info()
    assert info["n_trials"] == sum(ICUB_TRIALS.values()) == 203
    assert info["n_classes_object"] == 10
    assert info["trials_per_label"]["object"] == dict(sorted(ICUB_TRIALS.items()))
    # ids follow loadGraspData.m's order; the unreliable full_coke is left out by default
    assert dataset.label_sets["object"] == list(ICUB_TRIALS)
    assert info["modalities"]["joints"]["channels"] == 9
    assert info["modalities"]["finger_tactile"]["channels"] == 5
    assert info["modalities"]["taxels"]["channels"] == 60
    generator = dataset.manifest["generator"]
    assert generator["skipped"] == [] and len(generator["excluded"]) == 27
    assert generator["rate_assumed"] is True


def test_icub_import_keeps_the_readme(icub_dataset):
    assert (icub_dataset / "README.txt").read_bytes() == (ICUB / "README.txt").read_bytes()
    assert "Copyright 2012 Harold Soh" in (icub_dataset / "README.txt").read_text()


def test_icub_trial_matches_its_file(icub_dataset):
    dataset = open_dataset(icub_dataset)
    index = next(i for i, e in enumerate(dataset.entries) if e["labels"]["object"] == "book")
    trial = dataset.load(index)
    assert trial.meta["file"] == "book_1.txt" and trial.meta["trial"] == 1
    assert trial.meta["rate_assumed"] is True and trial.meta["unreliable"] is False
    lines = (ICUB / "iCubGraspDataset" / "book_1.txt").read_text().splitlines()
    n = (len(lines) - 1) // 7
    joints, taxels = trial.streams["joints"], trial.streams["taxels"]
    assert joints.values.shape == (n, 9) and taxels.values.shape == (n, 60)
    assert trial.streams["finger_tactile"].values.shape == (n, 5)
    np.testing.assert_array_equal(joints.t, np.arange(n) / 10.0)
    np.testing.assert_array_equal(joints.values[-1], [float(x) for x in lines[-7].split()])
    np.testing.assert_array_equal(
        trial.streams["finger_tactile"].values[0], [float(x) for x in lines[2].split()]
    )
    little = [float(x) for x in lines[7].split()]
    np.testing.assert_array_equal(taxels.values[0, 48:], little)
    assert taxels.channels[48] == "little.taxel1" and taxels.channels[11] == "thumb.taxel12"
    assert joints.channels[0] == "joint7.hand_finger" and joints.units == ["deg"] * 9


def test_icub_import_checks_clean(icub_dataset, capsys):
    assert main(["dataset", "check", str(icub_dataset), "--no-progress"]) == 0
    assert "all 203 trials read and valid" in capsys.readouterr().out


def test_icub_import_refuses_a_folder_with_content(icub_dataset, capsys):
    before = sorted(os.listdir(icub_dataset))
    assert main(["import", "icub", str(ICUB), "--out", str(icub_dataset)]) == 2
    _one_line_error(capsys, "neurohand import: error:", "not an empty folder")
    assert sorted(os.listdir(icub_dataset)) == before


@needs_icub
def test_icub_include_unreliable(tmp_path, capsys):
    src = tmp_path / "src"
    (src / "iCubGraspDataset").mkdir(parents=True)
    shutil.copy(ICUB / "README.txt", src)
    for name in ("full_coke_1.txt", "full_coke_2.txt", "book_3.txt"):
        shutil.copy(ICUB / "iCubGraspDataset" / name, src / "iCubGraspDataset")
    args = ["import", "icub", str(src / "iCubGraspDataset"), "--no-progress", "--rate-hz", "50"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert "left out 2 recordings of full_coke" in capsys.readouterr().out
    assert open_dataset(tmp_path / "a").label_sets["object"] == ["book"]
    assert main(args + ["--out", str(tmp_path / "b"), "--include-unreliable"]) == 0
    dataset = open_dataset(tmp_path / "b")
    assert dataset.label_sets["object"] == ["book", "full_coke"]
    assert [t.meta["unreliable"] for t in dataset] == [False, True, True]
    assert dataset.load(0).streams["taxels"].rate_hz == 50.0


# crafted recordings: the README's layout, with one thing broken at a time


def _slice(k):
    counts = (9, 5, 12, 12, 12, 12, 12)
    return [" ".join("%.1f" % (200 + k + j) for j in range(n)) + " " for n in counts]


def _recording(slices=3, header="-10000"):
    return "\r\n".join([header] + sum((_slice(k) for k in range(slices)), [])) + "\r\n"


def _replace_line(text, number, line):
    lines = text.split("\r\n")
    lines[number - 1] = line
    return "\r\n".join(lines)


MALFORMED = [
    ("truncated", _recording().rsplit("\r\n", 4)[0], 16, "time slice 3 is truncated"),
    ("non-numeric", _replace_line(_recording(), 10, "1 2 x3 4 5"), 10, "non-numeric value 'x3'"),
    ("count", _replace_line(_recording(), 4, "1.0 " * 11), 4, "expected 12 values, found 11"),
    ("nan", _replace_line(_recording(), 2, "nan " * 9), 2, "non-finite value 'nan'"),
    ("binary", _replace_line(_recording(), 3, "1 2 \xe9 4 5"), 3, "not a line of text"),
    ("header", "1 2 3\n" + _recording().split("\r\n", 1)[1], 1, "one-number header"),
]


def test_crafted_recording_reads(tmp_path):
    path = tmp_path / "mug_1.txt"
    path.write_text(_recording(slices=4), newline="")
    joints, finger_tactile, taxels = icub.read_recording(path)
    assert joints.shape == (4, 9) and finger_tactile.shape == (4, 5) and taxels.shape == (4, 60)
    assert taxels[3, -1] == 203 + 11 and joints[0, 0] == 200


@pytest.mark.parametrize("name, text, line, message", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_recording_names_file_and_line(tmp_path, name, text, line, message):
    path = tmp_path / "mug_1.txt"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(DatasetError) as error:
        icub.read_recording(path)
    assert "%s:%d: " % (path, line) in str(error.value) and message in str(error.value)


@pytest.mark.parametrize("text, message", [("", "empty file"), ("-10000\r\n", "no time slice")])
def test_empty_recordings(tmp_path, text, message):
    path = tmp_path / "mug_1.txt"
    path.write_text(text)
    with pytest.raises(DatasetError, match=message):
        icub.read_recording(path)


def _crafted_source(tmp_path, files):
    src = tmp_path / "src"
    src.mkdir()
    (src / "README.txt").write_text("Copyright: test recordings\n")
    for name, text in files.items():
        (src / name).write_bytes(text.encode("latin-1"))
    return src


def test_import_skips_and_lists_bad_files(tmp_path, capsys):
    src = _crafted_source(
        tmp_path,
        {
            "mug_1.txt": _recording(2),
            "mug_2.txt": MALFORMED[1][1],
            "pear_1.txt": _recording(5),
            "mug_01.txt": _recording(1),  # the same trial as mug_1.txt
            "notes.txt": "not a recording",
        },
    )
    out = tmp_path / "out"
    assert main(["import", "icub", str(src), "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "wrote 2 trials of 2 objects" in text and "skipped 3 files" in text
    assert "mug_2.txt:10: non-numeric value 'x3'" in text
    assert "notes.txt: name is not <object>_<trial>.txt" in text
    assert "mug_1.txt: the same trial as mug_01.txt" in text
    dataset = open_dataset(out)
    assert dataset.label_sets["object"] == ["mug", "pear"]  # unknown objects, sorted
    assert [e["labels"]["object"] for e in dataset.entries] == ["mug", "pear"]
    assert len(dataset.manifest["generator"]["skipped"]) == 3
    assert (out / "README.txt").read_text() == "Copyright: test recordings\n"


def test_import_with_no_readable_file_fails_and_writes_nothing(tmp_path, capsys):
    src = _crafted_source(tmp_path, {"mug_1.txt": MALFORMED[0][1], "mug_2.txt": ""})
    out = tmp_path / "out"
    assert main(["import", "icub", str(src), "--out", str(out)]) == 2
    _one_line_error(capsys, "no trial could be read (2 files skipped", "mug_1.txt:16:")
    assert not out.exists()


def test_import_needs_the_readme(tmp_path, capsys):
    src = _crafted_source(tmp_path, {"mug_1.txt": _recording(2)})
    (src / "README.txt").unlink()
    assert main(["import", "icub", str(src), "--out", str(tmp_path / "out")]) == 2
    _one_line_error(capsys, "no README.txt beside the recordings")
    assert not (tmp_path / "out").exists()


def test_import_rejects_a_bad_rate(tmp_path, capsys):
    src = _crafted_source(tmp_path, {"mug_1.txt": _recording(2)})
    with pytest.raises(SystemExit) as exit_info:
        main(["import", "icub", str(src), "--out", str(tmp_path / "o"), "--rate-hz", "0"])
    assert exit_info.value.code == 2
    assert "--rate-hz: must be a positive number" in capsys.readouterr().err


def test_help_lists_the_new_commands(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "dataset" in out and "import" in out


def test_zipfile_damage_helper_really_hits_zipfile(tmp_path):
    """The damaged-header case exercises zipfile's NotImplementedError, which the loader
    used to let through as a traceback."""
    path = tmp_path / "t.npz"
    write_trial(path, _trial())
    _damaged_zip_header(path)
    with pytest.raises(NotImplementedError):
        with zipfile.ZipFile(path) as z:
            z.read(z.namelist()[0])


def test_archives_declaring_more_than_they_hold_are_refused_before_reading(tmp_path, monkeypatch):
    """A .npy header claiming a 10**13 x 12 array, and a member that inflates past the limit:
    both refused from the zip directory and the header, before NumPy allocates anything."""
    import io
    import zipfile

    from neurohand.dataset import archive
    from neurohand.dataset.spikes import load_spikes

    path = tmp_path / "trial-00001.npz"
    write_trial(path, _trial())
    with zipfile.ZipFile(path) as z:
        members = {name: z.read(name) for name in z.namelist()}
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10**13, 12)}
    )
    name = next(n for n in members if n.endswith(".values.npy"))
    members[name] = header.getvalue() + members[name][-96:]
    with zipfile.ZipFile(path, "w") as z:
        for member, data in members.items():
            z.writestr(member, data)
    with pytest.raises(DatasetError, match=r"declares a 10000000000000x12 float64 array"):
        read_trial(path)

    monkeypatch.setattr(archive, "MAX_MEMBER_BYTES", 1 << 20)
    big = tmp_path / "big.npz"
    np.savez_compressed(big, spikes=np.zeros((4, 1 << 20), dtype=np.uint8))  # 4 MB of zeros
    assert big.stat().st_size < 100_000
    with pytest.raises(DatasetError, match=r"spikes.npy inflates to 0.00419 GB"):
        load_spikes(big)


def _manifest_with(dataset_dir, edit):
    import json

    path = dataset_dir / "manifest.json"
    manifest = json.loads(path.read_text())
    edit(manifest)
    path.write_text(json.dumps(manifest))


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(label_sets=[["mug"]]), "manifest.label_sets must be an object, not [["),
    (lambda m: m["trials"][0].update(labels=["mug"]), "manifest.trials[0].labels must be an obj"),
    (lambda m: m["trials"][1].update(file=7), "manifest.trials[1].file must be a string, not 7"),
    (lambda m: m["streams"]["fingertip"].update(channels=12),
     "manifest.streams.fingertip.channels must be a list, not 12"),
    (lambda m: m["streams"]["fingertip"].update(rate_hz="350"),
     "manifest.streams.fingertip.rate_hz must be a number, not '350'"),
    (lambda m: m["label_sets"].update(object="mug"), "manifest.label_sets.object must be a list"),
])  # fmt: skip
def test_wrong_json_types_in_a_manifest_name_the_field(dataset_dir, edit, message, capsys):
    from neurohand.cli import main

    _manifest_with(dataset_dir, edit)
    for command in ("check", "info"):
        assert main(["dataset", command, str(dataset_dir)]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1


@pytest.mark.parametrize("meta_change, message", [
    ({"labels": ["mug"]}, "meta.labels must be an object"),
    ({"streams": {"s": {"channels": "ab"}}}, "meta.streams.s.channels must be a list, not 'ab'"),
    ({"streams": {"s": {"channels": ["a", "b"], "units": ["N", "N"], "rate_hz": "10"}}},
     "meta.streams.s.rate_hz must be a number, not '10'"),
    ({"labels": {"object": 3}}, "meta.labels.object must be a string or null, not 3"),
])  # fmt: skip
def test_wrong_json_types_in_a_trial_meta_name_the_field(tmp_path, meta_change, message):
    path = tmp_path / "trial-00001.npz"
    _raw_trial(path, _meta(**meta_change), {"s.t": np.arange(3.0), "s.values": np.zeros((3, 2))})
    with pytest.raises(DatasetError) as error:
        read_trial(path)
    assert message in str(error.value)
