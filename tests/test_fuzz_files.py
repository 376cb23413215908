"""Damaged and hostile files against every command that reads them: manifests and trial metas
with fields of the wrong type or missing, trial files, spike tensors and model files with
bytes flipped, zeroed, cut or inserted. Each command must end with exit 0, or exit 2 and one
line naming what is wrong: never a traceback (an exception escaping main fails the test),
never unbounded memory. Hypothesis runs derandomized, so CI sees the same cases every time.
"""

import json
import resource
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neurohand.cli import main

SETTINGS = settings(max_examples=30, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])  # fmt: skip
PEAK_RSS_LIMIT_GB = 6.0
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A three-trial dataset, its spike tensor and an SNN trained on it for one epoch."""
    root = tmp_path_factory.mktemp("fuzz")
    data = root / "grasps"
    assert main(["simulate", "grasp", "--out", str(data), "--objects", "mug",
                 "--trials-per-pose", "1", "--no-progress", "--workers", "1"]) == 0  # fmt: skip
    spikes = root / "spikes.npz"
    assert main(["encode", "--data", str(data), "--out", str(spikes), "--workers", "1",
                 "--no-progress"]) == 0  # fmt: skip
    model = root / "model.pt"
    assert main(["train", "--data", str(spikes), "--epochs", "1", "--out", str(model),
                 "--task", "object-pose", "--no-progress"]) == 0  # fmt: skip
    return {"data": data, "spikes": spikes, "model": model}


def _ends_cleanly(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert "Traceback" not in err and err.strip().count("\n") == 0, err
    return code


# --- JSON: any field replaced by a value of another type, or removed ----------------------

JSON_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**40), 2**40), st.floats(allow_nan=False),
    st.text(max_size=8), st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)  # fmt: skip


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _paths(item, prefix + (key,))
    elif isinstance(value, list):
        for i, item in enumerate(value[:4]):
            yield from _paths(item, prefix + (i,))


def _mutate_json(document, pick, replacement, remove):
    paths = [p for p in _paths(document) if p]
    path = paths[pick % len(paths)]
    parent = document
    for key in path[:-1]:
        parent = parent[key]
    if remove and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = replacement
    return path


@SETTINGS
@given(pick=st.integers(0, 10**6), replacement=JSON_VALUES, remove=st.booleans())
def test_a_mutated_manifest(files, tmp_path, capsys, pick, replacement, remove):
    data = tmp_path / "d"
    shutil.rmtree(data, ignore_errors=True)
    shutil.copytree(files["data"], data)
    manifest = json.loads((data / "manifest.json").read_text())
    _mutate_json(manifest, pick, replacement, remove)
    (data / "manifest.json").write_text(json.dumps(manifest))
    for command in (
        ["dataset", "check", str(data), "--no-progress"],
        ["dataset", "info", str(data)],
    ):
        _ends_cleanly(command, capsys)


@SETTINGS
@given(pick=st.integers(0, 10**6), replacement=JSON_VALUES, remove=st.booleans())
def test_a_mutated_trial_meta(files, tmp_path, capsys, pick, replacement, remove):
    trial = tmp_path / "trial-00001.npz"
    with np.load(files["data"] / "trial-00001.npz") as archive:
        arrays = {name: archive[name] for name in archive.files}
    meta = json.loads(bytes(arrays["meta"]).decode())
    _mutate_json(meta, pick, replacement, remove)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(trial, **arrays)
    data = tmp_path / "d"
    shutil.rmtree(data, ignore_errors=True)
    shutil.copytree(files["data"], data)
    shutil.copy(trial, data / "trial-00001.npz")
    _ends_cleanly(["dataset", "check", str(data), "--no-progress"], capsys)
    _ends_cleanly(["plot", "trial", str(trial), "--out", str(tmp_path / "t.png")], capsys)


# --- bytes: flipped, zeroed, cut, inserted -------------------------------------------------

DAMAGE = st.lists(
    st.tuples(st.sampled_from(["flip", "zero", "cut", "insert"]), st.floats(0, 1),
              st.integers(1, 4096)),
    min_size=1, max_size=3,
)  # fmt: skip


def _damage(data, operations):
    data = bytearray(data)
    for kind, where, size in operations:
        at = int(where * max(len(data) - 1, 0))
        if kind == "flip":
            if data:
                data[at] ^= 1 << (size % 8)
        elif kind == "zero":
            data[at : at + size] = bytes(len(data[at : at + size]))
        elif kind == "cut":
            del data[at:]
        else:
            data[at:at] = bytes((at * 7 + i) & 0xFF for i in range(size))
    return bytes(data)


@SETTINGS
@given(operations=DAMAGE)
def test_a_damaged_trial_file(files, tmp_path, capsys, operations):
    data = tmp_path / "d"
    shutil.rmtree(data, ignore_errors=True)
    shutil.copytree(files["data"], data)
    path = data / "trial-00002.npz"
    path.write_bytes(_damage(path.read_bytes(), operations))
    _ends_cleanly(["dataset", "check", str(data), "--no-progress"], capsys)
    _ends_cleanly(["plot", "trial", str(path), "--out", str(tmp_path / "t.png")], capsys)


@SETTINGS
@given(operations=DAMAGE)
def test_a_damaged_spike_tensor(files, tmp_path, capsys, operations):
    spikes = tmp_path / "spikes.npz"
    spikes.write_bytes(_damage(files["spikes"].read_bytes(), operations))
    _ends_cleanly(["test", "--model", str(files["model"]), "--data", str(spikes)], capsys)


@SETTINGS
@given(operations=DAMAGE)
def test_a_damaged_model_file(files, tmp_path, capsys, operations):
    model = tmp_path / "model.pt"
    model.write_bytes(_damage(files["model"].read_bytes(), operations))
    _ends_cleanly(["test", "--model", str(model), "--data", str(files["spikes"])], capsys)
    _ends_cleanly(["export", str(model), "--nir", str(tmp_path / "m.nir")], capsys)


def test_memory_stayed_bounded():
    """After the cases above (this module runs in order): the process's peak memory."""
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    assert peak_gb < PEAK_RSS_LIMIT_GB, peak_gb
