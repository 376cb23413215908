"""The baselines' inputs: every raw channel of a trial, linearly interpolated to one common
grid (350 Hz from the trial's start, as the paper does for its LSTM and Transformer), and a
per-channel standardiser fitted on the training trials.

Grid: sample k is at t = k / rate_hz seconds on the trial's clock (0 = the trial's start),
k = 0 .. floor(duration_s * rate_hz), duration_s defaulting to the trial's own
(Trial.duration_s). Interpolation is np.interp per channel: linear between samples, and
constant outside them, so before a channel's first sample it reads its first value and after
its last sample its last value (no extrapolation, no invented zeros at the start). The skin
is event driven (send on delta); linear interpolation between its updates is the paper's
choice for all inputs and is kept here, though a hold would be closer to what the cell sent.

Sensor groups (the names of the paper's ablation, Table II), columns in this order:

    fingertip    12  the "fingertip" stream's channels (4 sensors x Fx Fy Fz)
    skin-force   21  for each cell its 3 normal forces      (skin values columns 0..2)
    skin-accel   21  for each cell its 3 accelerations      (columns 3..5)
    proprio      10  the "stretch" stream's channels (5 sensors x angle, stretch)
    skin-temp    14  for each cell its 2 temperatures           (columns 6..7)
    all          64  fingertip, skin-force, skin-accel, proprio: the object and pose tasks
                     leave the temperatures out, as the paper does

Skin rows are split by their `source` (the cell id); cells are taken in the order of the
stream's `sources`, or the sorted unique ids of `source` when it has none. A listed cell
that never sent a value contributes zeros. "fingertip_counts" (raw DAQ counts, the same
forces) is never used. A group whose stream the trial lacks is an error (ValueError), not
zeros: every trial of a data set must give the same columns.
"""

import numpy as np

from neurohand.layout import SENSOR_SETS, SKIN_ACCELERATIONS, SKIN_FORCES, SKIN_TEMPERATURES

from ..encoders.by_kind import encoded_streams

BASELINE_RATE_HZ = 350.0

# Skin value columns of each quantity, in the layout's order (3 forces, 3 accelerations,
# 2 temperatures per update).
_SKIN_COLUMNS = {
    "force": list(range(SKIN_FORCES)),
    "acc": list(range(SKIN_FORCES, SKIN_FORCES + SKIN_ACCELERATIONS)),
    "temp": list(
        range(
            SKIN_FORCES + SKIN_ACCELERATIONS,
            SKIN_FORCES + SKIN_ACCELERATIONS + SKIN_TEMPERATURES,
        )
    ),
}

# Each group as its parts: ("stream", name) or ("skin", quantity).
_RAW_OF_GROUP = {  # each neuron group's raw channels: a stream, or a part of the skin's
    "fingertip": ("stream", "fingertip"),
    "skin-force": ("skin", "force"),
    "skin-accel": ("skin", "acc"),
    "proprio": ("stream", "stretch"),
    "skin-temp": ("skin", "temp"),
}
# the sensor sets of the spikes (layout.SENSOR_SETS), and the skin's temperatures on their own
SENSOR_GROUPS = {
    name: tuple(_RAW_OF_GROUP[g] for g in groups)
    for name, groups in {**SENSOR_SETS, "skin-temp": ("skin-temp",)}.items()
}


def _parts(sensors):
    try:
        return SENSOR_GROUPS[sensors]
    except KeyError:
        raise ValueError(
            "unknown sensor group %r (one of %s)" % (sensors, ", ".join(SENSOR_GROUPS))
        ) from None


def _stream(trial, name):
    stream = trial.streams.get(name)
    if stream is None:
        raise ValueError("the trial has no %r stream" % name)
    return stream


def skin_cells(stream):
    """The cell ids of a skin stream, in column order: its `sources`, else the sorted ids."""
    if stream.sources is not None:
        return [int(c) for c in stream.sources]
    if stream.source is None:
        raise ValueError("the skin stream has no source column")
    return [int(c) for c in np.unique(stream.source)]


def channel_names(trial, sensors="all"):
    """The column names of raw_channels(trial, sensors), e.g. "thumb.Fx", "cell3.force0"."""
    names = []
    for kind, what in _parts(sensors):
        if kind == "stream":
            names += list(_stream(trial, what).channels)
        else:
            skin = _stream(trial, "skin")
            for cell in skin_cells(skin):
                names += ["cell%d.%s%d" % (cell, what, k) for k in range(len(_SKIN_COLUMNS[what]))]
    return names


def grid(duration_s, rate_hz=BASELINE_RATE_HZ):
    """Sample times of the common grid: k / rate_hz for k = 0 .. floor(duration_s * rate_hz)."""
    n = int(np.floor(duration_s * rate_hz + 1e-9)) + 1
    return np.arange(n, dtype=np.float64) / rate_hz


def _interp(t_grid, t, values):
    """(len(t_grid), channels) float32: each column of values linearly interpolated; zeros
    for a channel with no samples."""
    values = np.asarray(values, dtype=np.float64)
    out = np.zeros((len(t_grid), values.shape[1]), dtype=np.float32)
    if len(t) == 0:
        return out
    for c in range(values.shape[1]):
        out[:, c] = np.interp(t_grid, t, values[:, c])
    return out


def raw_channels(trial, sensors="all", rate_hz=BASELINE_RATE_HZ, duration_s=None):
    """(time, channels) float32: the group's raw channels on the common grid (module docstring);
    columns named by channel_names(trial, sensors)."""
    parts = _parts(sensors)
    if duration_s is None:
        duration_s = trial.duration_s
    t_grid = grid(duration_s, rate_hz)
    blocks = []
    for kind, what in parts:
        if kind == "stream":
            s = _stream(trial, what)
            blocks.append(_interp(t_grid, np.asarray(s.t, dtype=np.float64), s.values))
            continue
        skin = _stream(trial, "skin")
        cells = skin_cells(skin)
        columns = _SKIN_COLUMNS[what]
        values = np.asarray(skin.values)
        t = np.asarray(skin.t, dtype=np.float64)
        source = skin.source if skin.source is not None else np.full(len(t), cells[0])
        for cell in cells:
            rows = source == cell
            blocks.append(_interp(t_grid, t[rows], values[rows][:, columns]))
    return np.concatenate(blocks, axis=1)


def kind_columns(described, sensors="all"):
    """{stream: [column, ...]} of another hand's streams (a manifest's descriptions): every
    channel a receptor encodes (kind not "none": by_kind.encoded_streams), of every stream
    ("all") or of the one stream named by `sensors`."""
    streams = encoded_streams(described)
    if sensors != "all":
        if sensors not in streams:
            raise ValueError("no stream %r to read (this data has %s)"
                             % (sensors, ", ".join(streams)))  # fmt: skip
        streams = {sensors: streams[sensors]}
    return {name: [k for k, kind in enumerate(kinds) if kind != "none"]
            for name, kinds in streams.items()}  # fmt: skip


def stream_channel_names(described, columns):
    """ "<stream>.<channel>" of each column of stream_channels."""
    return ["%s.%s" % (name, described[name]["channels"][k])
            for name, cols in columns.items() for k in cols]  # fmt: skip


def stream_channels(trial, columns, rate_hz=BASELINE_RATE_HZ, duration_s=None):
    """(time, channels) float32: the given columns of the trial's streams ({stream: columns},
    kind_columns) on the common grid, as raw_channels does for the paper's hand; a stream the
    trial lacks gives zeros."""
    t_grid = grid(trial.duration_s if duration_s is None else duration_s, rate_hz)
    blocks = []
    for name, cols in columns.items():
        s = trial.streams.get(name)
        if s is None:
            blocks.append(np.zeros((len(t_grid), len(cols)), dtype=np.float32))
            continue
        values = np.asarray(s.values, dtype=np.float64)[:, cols]
        blocks.append(_interp(t_grid, np.asarray(s.t, dtype=np.float64), values))
    return np.concatenate(blocks, axis=1)


class Standardizer:
    """Per-channel standardisation, (x - mean_) / scale_, fitted on the training inputs.

    fit takes one (time, channels) array, a (trials, time, channels) array or a list of
    (time, channels) arrays (trials of different lengths); statistics pool every time step of
    every trial. A channel whose standard deviation is <= eps (a cell that never sent) gets
    scale 1, so it stays at 0 rather than dividing by zero. mean_ and scale_ are set only by
    fit (float64 internally, float32 out).
    """

    def __init__(self, eps=1e-8):
        self.eps = eps

    @staticmethod
    def _stack(X):
        if isinstance(X, (list, tuple)):
            return np.concatenate([np.asarray(x, dtype=np.float64) for x in X], axis=0)
        X = np.asarray(X, dtype=np.float64)
        return X.reshape(-1, X.shape[-1])

    def fit(self, X):
        flat = self._stack(X)
        if flat.shape[0] == 0:
            raise ValueError("no samples to fit")
        self.mean_ = flat.mean(axis=0)
        std = flat.std(axis=0)
        self.scale_ = np.where(std > self.eps, std, 1.0)
        self.n_features_in_ = flat.shape[1]
        return self

    def _check(self):
        if not hasattr(self, "mean_"):
            raise RuntimeError("Standardizer is not fitted: call fit first")

    def _apply(self, X, f):
        self._check()
        if isinstance(X, (list, tuple)):
            return [f(np.asarray(x, dtype=np.float64)).astype(np.float32) for x in X]
        return f(np.asarray(X, dtype=np.float64)).astype(np.float32)

    def transform(self, X):
        return self._apply(X, lambda x: (x - self.mean_) / self.scale_)

    def inverse_transform(self, X):
        return self._apply(X, lambda x: x * self.scale_ + self.mean_)

    def fit_transform(self, X):
        return self.fit(X).transform(X)
