"""Material classification from the palm's temperatures: the paper's thermal experiment.

Per trial:
  1. the skin temperature channels of the cells in contact (a cell is in contact when its
     mean force over the trial exceeds CONTACT_FORCE_N; a recording without force channels
     uses every cell), each held between its samples on the 1 ms grid;
  2. -> thermoreceptor spikes (Izhikevich RA behind the half-Gaussian tuning,
     encoders/currents.py);
  3. -> the differentiator neuron (encoders/differentiator.py, the paper's parameters);
  4. features: the mean inter-spike interval (MISI, ms) of the thermoreceptor output and of
     the differentiator output, each averaged over the trial's channels.
A channel with fewer than two output spikes has no interval to average: its MISI is the
recording's duration (the interval is at least that long: a censored value, so a silent
differentiator reads as a very long interval rather than as missing data). The number of
such channels is reported per trial.

The classifier is a linear SVM on the standardised log MISIs (a scikit-learn Pipeline), scored
on five stratified 70/30 splits, with the differentiator's MISI and without it, so that the
paper's question (can wood and PVC be told apart without the differentiator?) is answered by
the confusion matrices of the data at hand, simulated or recorded.
"""

import math
from dataclasses import dataclass

import numpy as np
from sklearn.model_selection import StratifiedShuffleSplit
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import FunctionTransformer, StandardScaler
from sklearn.svm import SVC

from ..atomicfile import writing
from ..encoders.currents import thermo_current
from ..encoders.differentiator import differentiate
from ..encoders.izhikevich import RA, simulate

CONTACT_FORCE_N = 0.3
DT_MS = 1.0
FEATURES_WITH = ("thermo_misi_ms", "differentiator_misi_ms")
FEATURES_WITHOUT = ("thermo_misi_ms",)


@dataclass
class TrialFeatures:
    thermo_misi_ms: float
    differentiator_misi_ms: float
    channels: int
    thermo_spikes: int
    differentiator_spikes: int
    silent_differentiator_channels: int


def _held(times_s, values, n_steps):
    """Sample values held on the 1 ms grid: row k is the latest sample at or before k ms."""
    steps = np.ceil(np.asarray(times_s) * 1000.0 / DT_MS - 1e-9).astype(np.int64)
    index = np.searchsorted(steps, np.arange(n_steps), side="right") - 1
    held = values[np.maximum(index, 0)]
    held[index < 0] = values[0]  # before its first sample a channel reads its first value
    return held


def _misi(spike_times_ms, duration_ms):
    if len(spike_times_ms) < 2:
        return duration_ms, True
    return float(np.mean(np.diff(spike_times_ms))), False


def temperature_channels(trial):
    """[(times_s, temperatures C)] of the cells in contact (see the module docstring)."""
    skin = trial.streams.get("skin")
    if skin is None:
        raise ValueError("no skin stream")
    units = skin.units
    temps = [i for i, u in enumerate(units) if u == "C"]
    forces = [i for i, u in enumerate(units) if u == "N"]
    if not temps:
        raise ValueError("the skin stream has no temperature channels (unit C)")
    sources = np.unique(skin.source) if skin.source is not None else [None]
    out, fallback = [], []
    for source in sources:
        rows = slice(None) if source is None else skin.source == source
        t, v = skin.t[rows], skin.values[rows].astype(np.float64)
        if not len(t):
            continue
        channels = [(t, v[:, c]) for c in temps]
        fallback += channels
        if not forces or v[:, forces].sum(axis=1).mean() > CONTACT_FORCE_N:
            out += channels
    if not fallback:
        raise ValueError("the skin stream holds no samples")
    return out or fallback


def trial_features(trial):
    channels = temperature_channels(trial)
    t0 = min(float(t[0]) for t, _ in channels)
    duration_s = max(float(t[-1]) for t, _ in channels) - t0
    n_steps = max(2, int(duration_s * 1000 / DT_MS))
    currents = np.column_stack(
        [thermo_current(_held(t - t0, v, n_steps)) for t, v in channels]
    ).astype(np.float32)
    steps, neurons = simulate(currents, RA, DT_MS)
    thermo, diff, silent, n_thermo, n_diff = [], [], 0, 0, 0
    duration_ms = n_steps * DT_MS
    for c in range(len(channels)):
        times = steps[neurons == c] * DT_MS
        out = differentiate(times)
        thermo.append(_misi(times, duration_ms)[0])
        misi, censored = _misi(out, duration_ms)
        diff.append(misi)
        silent += censored
        n_thermo += len(times)
        n_diff += len(out)
    return TrialFeatures(float(np.mean(thermo)), float(np.mean(diff)), len(channels),
                         n_thermo, n_diff, silent)  # fmt: skip


def classifier(seed=0):
    """The paper's classifier: a linear SVM, here on the standardised logarithms of the
    MISIs (intervals spread over orders of magnitude, a censored one most of all)."""
    return make_pipeline(
        FunctionTransformer(np.log10), StandardScaler(), SVC(kernel="linear", random_state=seed)
    )


def trials_needed(n_materials, test_size=0.3):
    """Fewest trials whose stratified splits put every material on both sides."""
    n = n_materials
    while math.ceil(test_size * n) < n_materials or n - math.ceil(test_size * n) < n_materials:
        n += 1
    return n


def evaluate(features, labels, materials, seed=0, splits=5, test_size=0.3):
    """Accuracy (mean, std) and the confusion matrix summed over stratified 70/30 splits."""
    x = np.asarray(features, dtype=np.float64)
    y = np.array([materials.index(m) for m in labels])
    splitter = StratifiedShuffleSplit(n_splits=splits, test_size=test_size, random_state=seed)
    scores, confusion = [], np.zeros((len(materials), len(materials)), dtype=int)
    for train, test in splitter.split(x, y):
        model = classifier(seed).fit(x[train], y[train])
        predicted = model.predict(x[test])
        scores.append(float(np.mean(predicted == y[test])))
        np.add.at(confusion, (y[test], predicted), 1)
    return {
        "mean": float(np.mean(scores)),
        "std": float(np.std(scores)),
        "per_split": scores,
        "confusion": {
            true: {pred: int(confusion[i, j]) for j, pred in enumerate(materials)}
            for i, true in enumerate(materials)
        },
    }


def feature_matrix(rows, names):
    return [[getattr(r, name) for name in names] for r in rows]


def plot_features(rows, labels, materials, out_path, seed=0):
    """The paper's feature scatter: one point per trial, a colour per material, and the
    decision regions of the SVM trained on every trial (in log-MISI axes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    raw = np.asarray(feature_matrix(rows, FEATURES_WITH), dtype=np.float64)
    x = np.log10(raw)
    y = np.array([materials.index(m) for m in labels])
    fig, ax = plt.subplots(figsize=(7, 5.5))
    if len(set(y)) > 1:
        model = classifier(seed).fit(raw, y)
        pad = 0.1 * (x.max(axis=0) - x.min(axis=0) + 1e-9)
        gx, gy = np.meshgrid(
            np.linspace(x[:, 0].min() - pad[0], x[:, 0].max() + pad[0], 300),
            np.linspace(x[:, 1].min() - pad[1], x[:, 1].max() + pad[1], 300),
        )
        grid = 10 ** np.column_stack([gx.ravel(), gy.ravel()])
        regions = model.predict(grid).reshape(gx.shape)
        ax.contourf(gx, gy, regions, levels=np.arange(len(materials) + 1) - 0.5, alpha=0.15,
                    cmap="tab10", vmin=0, vmax=9)  # fmt: skip
    for i, material in enumerate(materials):
        ax.scatter(x[y == i, 0], x[y == i, 1], color=plt.cm.tab10(i), label=material, s=25)
    ax.set_xlabel("log10 MISI of the thermoreceptor (ms)")
    ax.set_ylabel("log10 MISI of the differentiator (ms)")
    ax.legend()
    fig.tight_layout()
    with writing(out_path):
        fig.savefig(out_path, dpi=120)
    plt.close(fig)
