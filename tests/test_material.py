"""The simulated material experiment: heat-transfer physics (hil_sim.thermal), send-on-delta,
the dataset it writes (hil_sim.material) and the `neurohand simulate material` command."""

import argparse

import numpy as np
import pytest

from hil_sim import material, thermal
from hil_sim.send_on_delta import SendOnDelta
from neurohand.dataset import open_dataset
from neurohand.dataset.labels import MATERIALS
from neurohand.layout import SKIN_CELL_IDS

EPS = 1e-9


# --- physics -------------------------------------------------------------------------------


def test_effusivities_agree_with_the_reference():
    """docs/references.md [incropera]: oak about 380 (Incropera's oak 470), iron about 16,000, PVC
    about 450, LDPE 760-870; wood and PVC meet a cell within well under a degree."""
    e = {name: m.effusivity for name, m in thermal.SAMPLE_MATERIALS.items()}
    assert 350 < e["wood"] < 480
    assert 15_000 < e["iron"] < 18_000
    assert 420 < e["PVC"] < 500
    assert 760 < e["LDPE"] < 870
    cover = thermal.CELL_LAYERS[0].material.effusivity
    wood = thermal.contact_temperature(e["wood"], 43.0, cover, 31.0)
    pvc = thermal.contact_temperature(e["PVC"], 43.0, cover, 31.0)
    assert abs(wood - pvc) < 0.5


def _semi_infinite(refine, sample=thermal.PVC, cover_m=0.5e-3, t1=45.0, t2=31.0, seconds=10.0):
    """Two thick bodies (30 mm of `sample` at t1, a silicone cell at t2) in perfect contact:
    times, contact face and sensor face temperatures, and the columns' grid."""
    cell = (thermal.Layer(thermal.SILICONE, cover_m), thermal.Layer(thermal.SILICONE, 30e-3))
    column = thermal.Column([thermal.Layer(sample, 30e-3)], cell, refine=refine)
    temps = np.full((1, column.n_nodes), t2)
    temps[:, : column.face] = t1
    h = 1e12
    dt = min(0.004, column.stable_dt(h, 0.0, 0.0, 0.0))
    steps = int(round(seconds / dt))
    faces, _ = column.simulate(
        temps, 0.0, dt, np.full((steps, 1), h), 24.0, 50.0, 0.0, 0.0, 0.0,
        faces=[column.face, column.sensor],
    )  # fmt: skip
    return np.arange(steps + 1) * dt, faces[:, 0, 0], faces[:, 0, 1], column


def test_contact_face_takes_the_effusivity_weighted_mean():
    t, face, _, _ = _semi_infinite(1)
    t_c = thermal.contact_temperature(thermal.PVC.effusivity, 45.0, thermal.SILICONE.effusivity, 31)
    assert abs(face[t > 0.05] - t_c).max() < 0.05


def test_long_contact_reading_reaches_the_contact_temperature_within_the_lag():
    """A sensor of lag tau on the contact face reads T_c + (T2 - T_c) exp(-t / tau): the
    effusivity-weighted mean, as soon as the lag allows (deeper in, the erf test below)."""
    t, face, _, _ = _semi_infinite(1)
    tau = thermal.SENSOR_LAG_S
    reading = thermal.first_order_lag(face[:, None], t[1] - t[0], np.array([[tau]]), 31.0)
    reading = reading[:, 0, 0]
    t_c = thermal.contact_temperature(thermal.PVC.effusivity, 45.0, thermal.SILICONE.effusivity, 31)
    assert np.abs(reading - (t_c + (31.0 - t_c) * np.exp(-t / tau))).max() < 0.05
    assert abs(reading[t >= 6 * tau] - t_c).max() < 0.05


@pytest.mark.slow
def test_scheme_matches_the_erf_solution_and_converges():
    """The sensor face 0.5 mm into the cell against T_c + (T2 - T_c) erf(x / 2 sqrt(alpha t)):
    the error shrinks as the grid (and with it the step) is refined."""
    t_c = thermal.contact_temperature(thermal.PVC.effusivity, 45.0, thermal.SILICONE.effusivity, 31)
    errors = []
    for refine in (1, 2, 4):
        t, _, sensor, _ = _semi_infinite(refine)
        late = t >= 1.0
        exact = thermal.semi_infinite_profile(
            0.5e-3, t[late], t_c, 31.0, thermal.SILICONE.diffusivity
        )
        errors.append(float(np.abs(sensor[late] - exact).max()))
    assert errors[0] < 0.1
    assert errors[1] < 0.7 * errors[0] and errors[2] < 0.7 * errors[1]


def test_stable_step_keeps_the_maximum_principle_and_larger_is_refused():
    column = thermal.Column([thermal.Layer(thermal.IRON, 5e-3)])
    temps, _ = column.steady_state(50.0, 24.0, [31.0, 33.0])
    h = np.full((2000, 2), 2e4)
    dt = column.stable_dt(2e4)
    _, final = column.simulate(temps, 0.0, dt, h, 24.0, 50.0)
    assert 24.0 - EPS <= final.min() and final.max() <= 50.0 + EPS
    with pytest.raises(ValueError, match="stable"):
        column.simulate(temps, 0.0, 1.5 * dt, h, 24.0, 50.0)


def test_steady_state_is_steady():
    """Out of contact, in constant air and plate, nothing moves: the source q balances."""
    column = thermal.Column([thermal.Layer(thermal.RED_OAK, 5e-3)])
    temps, q = column.steady_state(50.0, 24.0, [30.0, 34.0])
    assert np.allclose(column.sensor_temperature(temps), [30.0, 34.0])
    _, final = column.simulate(temps, q, 0.004, np.zeros((2500, 2)), 24.0, 50.0)
    assert np.abs(final - temps).max() < 1e-6


def test_iron_heats_the_sensor_fastest_and_highest():
    curves = {}
    for name, m in thermal.SAMPLE_MATERIALS.items():
        t, _, reading, t_c = thermal.contact_response(m)
        rise = reading - reading[0]
        curves[name] = (reading, t[np.argmax(rise >= 0.63 * rise[-1])], t_c)
    at = {s: np.searchsorted(t, s) for s in (1.0, 5.0, 30.0)}
    for other in ("wood", "PVC", "LDPE"):
        assert curves["iron"][1] < curves[other][1]  # the time to 63 % of its 30 s rise
        for s, margin in ((1.0, 1.0), (5.0, 3.0), (30.0, 3.0)):
            assert curves["iron"][0][at[s]] > curves[other][0][at[s]] + margin
        assert curves["LDPE"][0][at[30.0]] > curves[other][0][at[30.0]] or other == "LDPE"
    assert curves["iron"][1] < 0.7 * min(curves[m][1] for m in ("wood", "PVC", "LDPE"))
    # wood and PVC are thermal near-twins: within a degree all along
    assert np.abs(curves["wood"][0] - curves["PVC"][0]).max() < 1.0
    assert abs(curves["wood"][2] - curves["PVC"][2]) < 1.0


def test_first_order_lag():
    dt, tau = 0.004, 0.7
    y = thermal.first_order_lag(np.ones((1000, 1)), dt, np.array([[tau]]), y0=0.0)[:, 0, 0]
    assert y[0] == 0.0
    assert abs(y[int(round(tau / dt))] - (1 - np.exp(-1))) < 2e-3  # the first half step
    t = np.arange(1000) * dt
    ramp = thermal.first_order_lag(t[:, None], dt, np.array([[tau]]), y0=-tau)[:, 0, 0]
    assert np.abs(ramp - (t - tau)).max() < 1e-5  # a ramp, tau behind


# --- send-on-delta -------------------------------------------------------------------------


def test_send_on_delta_rule():
    counts = np.zeros((100, 8), dtype=np.int64)
    counts[10:, 0] = 21  # force: 21 counts > 20 (0.02 N)
    counts[12:, 0] = 40  # 19 more: not enough
    counts[70:, 6] = 10  # temperature: 10 counts = 0.1 C is not more than the threshold
    counts[90:, 6] = 21  # 11 counts since the heartbeat at 85 is
    sent = material.send_on_delta(counts)
    assert list(sent) == [0, 10, 35, 60, 85, 90]


@pytest.mark.parametrize("slack", [0.0, 1e-9])
def test_send_on_delta_online_and_over_a_recording_send_the_same_samples(slack):
    """The emulated cells decide a sample at a time (due, sent), the simulated worlds over a
    whole recording (indices): one rule, the same samples, on a float clock whose periods
    add up to a hair under the heartbeat (where the slack matters)."""
    rng = np.random.default_rng(4)
    t = 0.0013 + np.cumsum(np.full(3000, 0.004))
    values = np.cumsum(rng.normal(0, 0.01, (3000, 8)), axis=0)
    values[1000:2000] = values[1000]  # still: only the heartbeat sends
    rule = SendOnDelta(np.full(8, 0.05), 0.1, slack)
    online = []
    for n in range(len(t)):
        if rule.due(t[n], values[n]):
            rule.sent(t[n], values[n])
            online.append(n)
    offline = SendOnDelta(np.full(8, 0.05), 0.1, slack).indices(t, values)
    assert online == offline.tolist()
    still = np.diff(offline[(offline > 1000) & (offline < 2000)])
    if slack:
        assert set(still.tolist()) == {25}
    else:  # the clock's rounding puts 25 periods under 0.1 s: the heartbeat a sample late
        assert 26 in set(still.tolist()) and set(still.tolist()) <= {25, 26}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("materials")
    args = argparse.Namespace(out=str(out), seed=3, workers=1, no_progress=True, trials=1)
    manifest = material.simulate(args)
    return out, manifest


def test_packets_follow_send_on_delta(dataset):
    out, _ = dataset
    delta = material._DELTA
    for trial in open_dataset(out):
        s = trial.streams["skin"]
        counts = np.concatenate(
            [np.rint(s.values[:, :3] * 1000), np.rint(s.values[:, 3:6] * 1024),
             np.rint(s.values[:, 6:] * 100)], axis=1,
        )  # fmt: skip
        for cell in SKIN_CELL_IDS:
            sel = s.source == cell
            t, c = s.t[sel], counts[sel]
            gaps = np.diff(t)
            assert gaps.min() >= 0.004 - EPS  # 250 Hz at most
            assert gaps.max() <= 0.1 + EPS  # the heartbeat
            assert t[0] <= 0.1 + EPS and t[-1] >= 30.0 - 0.1 - EPS
            moved = np.any(np.abs(np.diff(c, axis=0)) > delta, axis=1)
            assert np.all(moved | (gaps >= 0.1 - EPS))


# --- the dataset ---------------------------------------------------------------------------


def test_dataset_format(dataset):
    out, manifest = dataset
    ds = open_dataset(out)
    assert len(ds) == len(MATERIALS) == len(manifest["trials"])
    assert ds.label_sets == {"material": list(MATERIALS)}
    assert [e["labels"] for e in ds.entries] == [{"material": m} for m in MATERIALS]
    assert ds.manifest["generator"]["source"] == "hil_sim.material"
    info = ds.info()
    modalities = info["modalities"]
    assert (modalities["skin"]["channels"], modalities["skin"]["rate_hz"]) == (56, 250.0)
    assert modalities["skin_temperature"]["channels"] == 14
    assert info["n_materials"] == 4
    for trial in ds:
        s = trial.streams["skin"]
        assert s.units == ["N"] * 3 + ["g"] * 3 + ["C"] * 2
        assert set(np.unique(s.source)) == set(SKIN_CELL_IDS)
        assert s.t[0] == 0.0 and 30.0 - 0.1 < s.t[-1] <= 30.0
        assert s.values[0, :3].max() > material.TRIGGER_N  # the trigger row
        meta = trial.meta
        assert meta["source"] == "hil_sim.material" and meta["seed"] == 3
        assert meta["generator_version"] == material.GENERATOR_VERSION
        assert meta["material"]["effusivity"] > 0
        touching = meta["conditions"]["contact_cells"]
        assert 4 <= len(touching) <= 7
        for cell in SKIN_CELL_IDS:
            rows = s.values[s.source == cell]
            late = rows[len(rows) // 2 :]
            if cell in touching:
                assert late[:, :3].sum(axis=1).min() > 0.1  # still pressed
                assert rows[-1, 6] > rows[0, 6] + 1.0  # warmed
            else:
                assert late[:, :3].max() < material.TRIGGER_N
                assert abs(rows[-1, 6] - rows[0, 6]) < 0.3  # the air only
            assert np.abs(rows[:, 3:6]).max() < 0.05  # accelerations near zero


def test_determinism():
    spec = material.trial_specs(5, 1)[1]
    a, b = material.make_trial(spec), material.make_trial(spec)
    assert a.streams["skin"].values.tobytes() == b.streams["skin"].values.tobytes()
    assert a.streams["skin"].t.tobytes() == b.streams["skin"].t.tobytes()
    other = material.make_trial(material.trial_specs(6, 1)[1])
    assert other.streams["skin"].values.tobytes() != a.streams["skin"].values.tobytes()


@pytest.mark.slow
def test_cli(tmp_path, capsys):
    from neurohand.cli import main

    out = tmp_path / "materials"
    args = ["simulate", "material", "--out", str(out), "--trials", "2", "--no-progress"]
    assert main(args + ["--workers", "1"]) == 0
    assert "wrote 8 trials" in capsys.readouterr().out
    ds = open_dataset(out)
    assert [e["labels"]["material"] for e in ds.entries] == [m for m in MATERIALS for _ in "ab"]
    assert ds.load(7).streams["skin"].values.shape[1] == 8


@pytest.mark.slow
def test_material_user_mistakes_are_one_clear_line(tmp_path, capsys):
    """Too few trials for the 70/30 splits, and skin streams without samples."""
    from neurohand.cli import main
    from neurohand.dataset import open_dataset, write_trial

    data = tmp_path / "mat"
    assert main(["simulate", "material", "--out", str(data), "--trials", "2", "--no-progress",
                 "--workers", "1"]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["material", "--data", str(data), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "8 trials of 4 materials; the 70/30 splits need at least 11" in err
    dataset = open_dataset(data)
    for i, entry in enumerate(dataset.entries):
        trial = dataset.load(i)
        skin = trial.streams["skin"]
        skin.t, skin.values, skin.source = skin.t[:0], skin.values[:0], skin.source[:0]
        write_trial(data / entry["file"], trial)
    assert main(["material", "--data", str(data), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "trial-00001.npz: the skin stream holds no samples" in err and err.count("\n") == 1
