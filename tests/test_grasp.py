"""The simulated grasp world: trial structure, physics that a grasp must show, send-on-delta,
determinism, the dataset written by `neurohand simulate grasp`, and the trial figure."""

import numpy as np
import pytest

from hil_sim import grasp
from hil_sim.objects import OBJECT_TABLE, pose_geometry
from neurohand.dataset import open_dataset, read_trial, write_trial
from neurohand.dataset.labels import OBJECT_POSE_CLASSES, OBJECTS, POSES


@pytest.fixture(scope="module")
def specs():
    return grasp.trial_specs(4, seed=3)


def _trial(specs, obj, pose, k=0):
    spec = next(s for s in specs if s["object"] == obj and s["pose"] == pose and s["index"] == k)
    return grasp.make_trial(spec), spec


def test_specs_cover_objects_and_poses_with_drifting_placement(specs):
    assert len(specs) == 14 * 3 * 4
    assert {(s["object"], s["pose"]) for s in specs} == {(o, p) for o in OBJECTS for p in POSES}
    series = [s for s in specs if s["object"] == "mug" and s["pose"] == "top"]
    steps = np.diff([s["offset_mm"] for s in series], axis=0)
    assert np.all(np.abs(steps) < 15) and np.any(steps != 0)  # not put back: a random walk


def test_trial_streams_rates_and_labels(specs):
    trial, _ = _trial(specs, "tennis_ball", "lateral_rotated")
    assert trial.labels["object_pose"] == "tennis_ball/lateral"  # symmetric: poses merged
    s = trial.streams
    assert s["fingertip"].values.shape[1] == 12 and s["stretch"].values.shape[1] == 10
    assert s["skin"].values.shape[1] == 8 and set(np.unique(s["skin"].source)) == set(range(1, 8))
    for name, rate in (("fingertip", 350), ("stretch", 150)):
        assert np.median(np.diff(s[name].t)) == pytest.approx(1 / rate, rel=0.02)
    assert 5.0 < trial.duration_s < 8.0
    assert np.array_equal(
        s["fingertip_counts"].values, np.round(s["fingertip"].values * 16037 / 40)
    )


def test_forces_follow_the_grasp_phases(specs):
    trial, _ = _trial(specs, "mustard_bottle", "lateral_front")
    phases = trial.meta["phases_s"]
    tip = trial.streams["fingertip"]
    normal = tip.values[:, 2::3]
    before = tip.t < phases["close_start"]
    hold = (tip.t > phases["lift_start"] + phases["lift_s"]) & (tip.t < phases["lower_start"])
    after = tip.t > phases["release_start"] + phases["release_s"] + 0.1
    assert np.abs(normal[before]).max() < 0.2 and np.abs(normal[after]).max() < 0.3
    assert normal[hold].mean(axis=0).min() > 1.0  # every fingertip holds the bottle
    # Held in the air, the fingertips carry the bottle's weight as shear (0.603 kg).
    shear = np.abs(tip.values[hold][:, 1::3]).sum(axis=1)
    assert shear.mean() == pytest.approx(0.603 * 9.81, rel=0.15)


def test_weight_and_softness_show(specs):
    heavy, _ = _trial(specs, "sugar_box", "top")
    light, _ = _trial(specs, "gelatin_box", "top")

    def shear(trial):
        tip = trial.streams["fingertip"]
        hold = (tip.t > trial.meta["phases_s"]["lower_start"] - 0.5) & (
            tip.t < trial.meta["phases_s"]["lower_start"]
        )
        return np.abs(tip.values[hold][:, :2]).sum(axis=1).mean()

    assert shear(heavy) > 3 * shear(light)
    # A soft object lets the fingers close further than a rigid one of about the same size.
    soft = pose_geometry(OBJECT_TABLE["foam_brick"], "lateral_front")
    assert OBJECT_TABLE["foam_brick"].stiffness_n_per_mm < 1
    brick, _ = _trial(specs, "foam_brick", "lateral_front")
    assert soft.widths_mm[1] is not None
    stretch = brick.streams["stretch"].values[:, 2]  # index finger stretch (mm)
    rigid_close = (
        grasp.STRETCH_MM_PER_DEG
        * grasp.THETA_MAX_DEG[1]
        * (1 - soft.widths_mm[1] / grasp.OPEN_APERTURE_MM)
    )
    assert stretch.max() > rigid_close + 0.5


def test_skin_is_the_cells_packets_sent_on_delta(specs):
    """The skin stream holds what the adapter delivers: whole packet counts, sent on delta
    on those counts; replayed through the emulated cells, every sample comes out as it is."""
    from hil_sim.skin import (
        HEARTBEAT_S,
        EmulatedSkin,
        Replay,
        from_counts,
        thresholds_in_counts,
        to_counts,
    )
    from neurohand.sensors import skin as sk

    trial, _ = _trial(specs, "coffee_can", "top")
    skin = trial.streams["skin"]
    counts = to_counts(skin.values)
    assert np.array_equal(from_counts(counts).astype(np.float32), skin.values)
    limit = thresholds_in_counts(grasp.SKIN_THRESHOLDS, sk.DEFAULT_FORCE_COUNTS_PER_N)
    for cell in range(1, 8):
        rows = skin.source == cell
        t = skin.t[rows]
        gaps = np.diff(t)
        assert gaps.min() > 0.9 / 250 and gaps.max() < HEARTBEAT_S + 2 / 250
        changed = np.any(np.abs(np.diff(counts[rows], axis=0)) > limit, axis=1)
        assert np.all(changed | (gaps >= HEARTBEAT_S - 1e-9))
    assert len(skin.t) < 7 * 250 * trial.duration_s * 0.9  # fewer than periodic sending
    rows = skin.source == 3
    emulated = EmulatedSkin({3: Replay(skin.t[rows], skin.values[rows])})
    try:
        packets = [sk.unpack_packet(m) for m in emulated.tick(trial.duration_s)]
    finally:
        emulated.stop()
    sent = [np.concatenate(sk.to_physical(p)) for p in packets]
    assert np.array_equal(np.array(sent, dtype=np.float32), skin.values[rows])


def test_trials_are_deterministic(specs):
    a, _ = _trial(specs, "banana", "top", 1)
    b, _ = _trial(specs, "banana", "top", 1)
    c, _ = _trial(specs, "banana", "top", 2)
    assert np.array_equal(a.streams["skin"].values, b.streams["skin"].values)
    assert not np.array_equal(
        a.streams["fingertip"].values[:100], c.streams["fingertip"].values[:100]
    )


@pytest.mark.slow
def test_simulate_grasp_command_and_dataset_info(tmp_path, capsys):
    from neurohand.cli import main

    out = tmp_path / "grasp"
    assert main(["simulate", "grasp", "--out", str(out), "--trials-per-pose", "1",
                 "--no-progress"]) == 0  # fmt: skip
    dataset = open_dataset(out)
    info = dataset.info()
    assert info["n_trials"] == 42
    assert info["n_classes_object"] == 14 and info["n_classes_object_pose"] == 37
    m = info["modalities"]
    assert (m["fingertip"]["channels"], m["fingertip"]["rate_hz"]) == (12, 350.0)
    assert (m["skin_force"]["channels"], m["skin_acceleration"]["channels"]) == (21, 21)
    assert (m["skin_temperature"]["channels"], m["skin"]["rate_hz"]) == (14, 250.0)
    assert (m["stretch"]["channels"], m["stretch"]["rate_hz"]) == (10, 150.0)
    assert sorted(dataset.label_sets["object_pose"]) == sorted(OBJECT_POSE_CLASSES)
    trial = dataset.load(7)
    assert trial.labels == dataset.entries[7]["labels"]
    capsys.readouterr()

    figure = tmp_path / "trial.png"
    assert main(["plot", "trial", str(out / "trial-00001.npz"), "--out", str(figure)]) == 0
    assert figure.stat().st_size > 20_000


def test_simulate_grasp_rejects_bad_arguments(tmp_path, capsys):
    from neurohand.cli import main

    assert main(["simulate", "grasp", "--out", str(tmp_path), "--objects", "teapot"]) == 2
    assert "unknown object teapot" in capsys.readouterr().err
    assert main(["simulate", "grasp", "--out", str(tmp_path / "g"), "--objects", "mug",
                 "--trials-per-pose", "1", "--no-progress"]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["simulate", "grasp", "--out", str(tmp_path / "g"), "--objects", "mug"]) == 2
    assert "already holds a dataset" in capsys.readouterr().err
    assert main(["plot", "trial", str(tmp_path / "missing.npz"), "--out", "x.png"]) == 2
    assert "no such trial file" in capsys.readouterr().err
    from neurohand.dataset import Trial, write_trial

    write_trial(tmp_path / "empty.npz", Trial(labels={"object": "mug"}, streams={}, meta={}))
    assert main(["plot", "trial", str(tmp_path / "empty.npz"), "--out", "x.png"]) == 2
    assert "the trial holds no samples to plot" in capsys.readouterr().err


def test_a_simulated_trial_round_trips_through_the_format(specs, tmp_path):
    trial, spec = _trial(specs, "pear", "lateral_rotated")
    write_trial(tmp_path / "t.npz", trial)
    back = read_trial(tmp_path / "t.npz")
    assert back.meta["spec"] == spec and back.labels == trial.labels
    for name, stream in trial.streams.items():
        assert np.array_equal(back.streams[name].values, stream.values)
        assert np.array_equal(back.streams[name].t, stream.t)
    assert back.streams["skin"].sources == list(range(1, 8))


def test_placement_sessions_put_the_objects_down_afresh():
    from hil_sim.grasp import session_specs, trial_specs

    one = trial_specs(2, 5)
    assert session_specs(2, 5, 1) == one  # a single session is the plain dataset
    two = session_specs(2, 5, 2)
    assert len(two) == 2 * len(one) and two[: len(one)] == one
    first = {(s["object"], s["pose"]): s["offset_mm"] for s in one if s["index"] == 0}
    again = {(s["object"], s["pose"]): s["offset_mm"] for s in two[len(one) :] if s["index"] == 0}
    assert first.keys() == again.keys() and all(first[k] != again[k] for k in first)
