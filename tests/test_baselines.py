"""The baselines' inputs (sensor groups, interpolation to 350 Hz, the standardiser) and models
(LSTM, Transformer: shapes, learning a separable problem, gradients, positional encoding)."""

import math

import numpy as np
import pytest
import torch

from neurohand.baselines import (
    LSTMClassifier,
    Standardizer,
    TransformerClassifier,
    channel_names,
    raw_channels,
    sinusoidal_encoding,
)
from neurohand.dataset import Stream, Trial
from neurohand.layout import AXES, FINGERTIPS

CELLS = [1, 2, 3, 4, 5, 6, 7]


def _trial(duration=1.0):
    """Fingertip 350 Hz (12), stretch 150 Hz (10), fingertip_counts (ignored), and an
    event-driven skin stream listing 7 cells of which only 2 and 5 send (cell 7 never)."""
    rng = np.random.default_rng(0)
    t_tip = np.arange(int(duration * 350) + 1) / 350.0
    t_str = np.arange(int(duration * 150) + 1) / 150.0
    # cell 2 updates irregularly, cell 5 only twice, starting late
    t2 = np.sort(rng.uniform(0.05, duration, 30))
    t5 = np.array([0.4, 0.8])
    t_skin = np.concatenate([t2, t5])
    order = np.argsort(t_skin, kind="stable")
    source = np.concatenate([np.full(len(t2), 2), np.full(len(t5), 5)])[order]
    skin_values = np.zeros((len(t_skin), 8), dtype=np.float32)
    skin_values[source == 2] = np.arange(8, dtype=np.float32) + 1.0  # cell 2: 1..8
    skin_values[source == 5] = [[10.0] * 8, [20.0] * 8]  # cell 5: 10 then 20
    streams = {
        "fingertip": Stream(
            t=t_tip,
            values=rng.normal(size=(len(t_tip), 12)).astype(np.float32),
            channels=["%s.F%s" % (f, a) for f in FINGERTIPS for a in AXES],
            units=["N"] * 12,
            rate_hz=350.0,
        ),
        "fingertip_counts": Stream(
            t=t_tip,
            values=np.zeros((len(t_tip), 12), dtype=np.int32),
            channels=["c%d" % k for k in range(12)],
            units=["count"] * 12,
            rate_hz=350.0,
        ),
        "skin": Stream(
            t=t_skin[order],
            values=skin_values,
            channels=["force0", "force1", "force2", "acc0", "acc1", "acc2", "temp0", "temp1"],
            units=["N"] * 3 + ["g"] * 3 + ["C"] * 2,
            rate_hz=250.0,
            event_driven=True,
            source=source.astype(np.int32),
            sources=CELLS,
        ),
        "stretch": Stream(
            t=t_str,
            values=rng.normal(size=(len(t_str), 10)),
            channels=["s%d.%s" % (k, q) for k in range(5) for q in ("angle", "stretch")],
            units=["deg", "mm"] * 5,
            rate_hz=150.0,
        ),
    }
    return Trial(labels={"object": "cup"}, streams=streams)


@pytest.mark.parametrize(
    "group, n", [("all", 64), ("fingertip", 12), ("skin-force", 21), ("skin-accel", 21),
                 ("proprio", 10), ("skin-temp", 14)],
)  # fmt: skip
def test_group_shapes(group, n):
    trial = _trial()
    x = raw_channels(trial, group)
    assert x.dtype == np.float32
    assert x.shape == (351, n)  # 0 .. 1 s at 350 Hz inclusive
    names = channel_names(trial, group)
    assert len(names) == n and len(set(names)) == n
    assert raw_channels(trial, group, duration_s=2.0).shape == (701, n)


def test_all_is_the_groups_without_temperature():
    trial = _trial()
    x = raw_channels(trial, "all")
    parts = [raw_channels(trial, g) for g in ("fingertip", "skin-force", "skin-accel", "proprio")]
    np.testing.assert_array_equal(x, np.concatenate(parts, axis=1))
    names = channel_names(trial, "all")
    assert not any(".temp" in n for n in names)
    assert channel_names(trial, "skin-temp") == [
        "cell%d.temp%d" % (c, k) for c in CELLS for k in range(2)
    ]
    assert not any(n.startswith("c") and n[1:].isdigit() for n in names)  # no counts


def test_skin_split_by_cell():
    trial = _trial()
    x = raw_channels(trial, "skin-force")
    names = channel_names(trial, "skin-force")
    assert names[:3] == ["cell1.force0", "cell1.force1", "cell1.force2"]
    col = {n: i for i, n in enumerate(names)}
    for cell in (1, 3, 4, 6, 7):  # never sent: zeros
        assert not x[:, col["cell%d.force0" % cell]].any()
    np.testing.assert_allclose(x[:, col["cell2.force1"]], 2.0)  # constant, held before first
    t = np.arange(351) / 350.0
    c5 = x[:, col["cell5.force0"]]
    np.testing.assert_allclose(c5[t <= 0.4], 10.0)  # first value before the first sample
    np.testing.assert_allclose(c5[t >= 0.8], 20.0, rtol=1e-6)
    k = 210  # t = 0.6: halfway between the two updates
    np.testing.assert_allclose(c5[k], 15.0, rtol=1e-5)
    acc = raw_channels(trial, "skin-accel")
    np.testing.assert_allclose(acc[:, 3], 4.0)  # cell 2's first acceleration (column 3)


def test_sorted_ids_without_sources():
    trial = _trial()
    trial.streams["skin"].sources = None
    assert channel_names(trial, "skin-force")[::3] == ["cell2.force0", "cell5.force0"]
    assert raw_channels(trial, "skin-force").shape == (351, 6)


def test_linear_interpolation_exact():
    t = np.arange(0.1, 1.0, 1 / 150.0)  # 150 Hz, starting late
    values = np.column_stack([3.0 * t + 1.0 - 0.5 * k * t for k in range(10)])
    trial = Trial(labels={}, streams={"stretch": Stream(t, values, list("abcdefghij"), [""] * 10,
                                                        150.0)})  # fmt: skip
    x = raw_channels(trial, "proprio", duration_s=1.0)
    g = np.arange(351) / 350.0
    inside = (g >= t[0]) & (g <= t[-1])
    for k in range(10):
        expect = 3.0 * g + 1.0 - 0.5 * k * g
        np.testing.assert_allclose(x[inside, k], expect[inside], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(x[g < t[0], k], values[0, k], rtol=1e-6)
        np.testing.assert_allclose(x[g > t[-1], k], values[-1, k], rtol=1e-6)


def test_errors():
    trial = _trial()
    with pytest.raises(ValueError, match="unknown sensor group"):
        raw_channels(trial, "tongue")
    del trial.streams["stretch"]
    with pytest.raises(ValueError, match="stretch"):
        raw_channels(trial, "all")


def test_standardizer_round_trip():
    rng = np.random.default_rng(1)
    trials = [rng.normal(5.0, 3.0, size=(n, 4)) for n in (50, 80)]
    for t in trials:
        t[:, 3] = 7.0  # constant channel: scale 1, not a division by zero
    s = Standardizer()
    assert not hasattr(s, "mean_")
    with pytest.raises(RuntimeError):
        s.transform(trials[0])
    z = s.fit_transform(trials)
    flat = np.concatenate(z)
    np.testing.assert_allclose(flat[:, :3].mean(axis=0), 0.0, atol=1e-5)
    np.testing.assert_allclose(flat[:, :3].std(axis=0), 1.0, atol=1e-5)
    np.testing.assert_allclose(flat[:, 3], 0.0)
    assert s.scale_[3] == 1.0
    for a, b in zip(trials, s.inverse_transform(z)):
        np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-4)
    stacked = np.stack([trials[0][:50], trials[1][:50]])
    assert s.transform(stacked).shape == (2, 50, 4)
    assert Standardizer(eps=1e-3).eps == 1e-3  # parameters in the constructor only


def _separable(seed, n=32, time=60, channels=5):
    """Class 1 has a positive bump in channel 2 mid-sequence; noise elsewhere."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, time, channels, generator=g) * 0.5
    y = torch.arange(n) % 2
    x[y == 1, time // 3 : 2 * time // 3, 2] += 2.0
    return x, y


@pytest.mark.slow
@pytest.mark.parametrize(
    "make",
    [
        lambda: LSTMClassifier(5, 2, hidden=32, layers=2),
        lambda: LSTMClassifier(5, 2, hidden=32, layers=2, readout="last"),
        lambda: TransformerClassifier(5, 2, d_model=32, downsample=4, dropout=0.0),
    ],
    ids=["lstm-mean", "lstm-last", "transformer"],
)
def test_models_learn_separable(make):
    torch.manual_seed(0)
    model = make()
    x, y = _separable(0)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(60):
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(model(x), y)
        loss.backward()
        for p in model.parameters():
            assert p.grad is not None and torch.isfinite(p.grad).all()
        opt.step()
    x_test, y_test = _separable(1)
    assert (model.predict(x_test) == y_test).float().mean() >= 0.95
    assert model.training  # predict restores the mode


def test_paper_sizes_and_shapes():
    lstm = LSTMClassifier(78, 37)
    assert lstm.lstm.hidden_size == 128 and lstm.lstm.num_layers == 2
    tr = TransformerClassifier(78, 37)
    assert len(tr.encoder.layers) == 4
    layer = tr.encoder.layers[0]
    assert layer.self_attn.num_heads == 4 and layer.linear1.out_features == 256
    x = torch.randn(2, 2100, 78)  # 6 s at 350 Hz
    assert tr(x).shape == (2, 37)
    assert tr.predict(x).shape == (2,)
    assert lstm(x[:, :101]).shape == (2, 37)  # 101 steps: an odd length is fine
    with pytest.raises(ValueError, match="max_len"):
        TransformerClassifier(3, 2, max_len=10, downsample=1)(torch.randn(1, 11, 3))


def test_positional_encoding():
    d = 64
    pe = sinusoidal_encoding(10, d)
    assert pe.shape == (10, d)
    np.testing.assert_allclose(pe[0, 0::2], 0.0)
    np.testing.assert_allclose(pe[0, 1::2], 1.0)
    for i in range(d // 2):
        w = 1.0 / 10000.0 ** (2 * i / d)
        assert pe[1, 2 * i].item() == pytest.approx(math.sin(w), abs=1e-6)
        assert pe[1, 2 * i + 1].item() == pytest.approx(math.cos(w), abs=1e-6)
    tr = TransformerClassifier(3, 2, d_model=d, max_len=10)
    torch.testing.assert_close(tr.positions, pe)


def test_every_sensor_set_of_the_spikes_has_its_raw_channels():
    from neurohand.baselines.inputs import SENSOR_GROUPS
    from neurohand.layout import SENSOR_SETS

    raw_group = {"fingertip": ("stream", "fingertip"), "skin-force": ("skin", "force"),
                 "skin-accel": ("skin", "acc"), "proprio": ("stream", "stretch")}  # fmt: skip
    for name, groups in SENSOR_SETS.items():
        assert SENSOR_GROUPS[name] == tuple(raw_group[g] for g in groups), name
