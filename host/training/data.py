"""What the networks train on, from either kind of data on disk:

    a dataset folder (manifest.json + trials)   the SNN gets the trials encoded by the host's
                                                receptor models and the firmware's spindle
                                                encoder (encoders/batch.py), binned at bin_ms:
                                                the paper's hand's encoders for its streams,
                                                any other hand's by channel kind (with a
                                                calibration fitted on the folder's trials,
                                                or a model's); the baselines get the raw
                                                channels on the 350 Hz grid
                                                (baselines/inputs.py)
    a spike-tensor file (.npz)                  both get its spike counts (the SNN as they
                                                are, the baselines transposed to time-major);
                                                bin_ms may coarsen it by a whole factor

Tasks name label sets: "object" (14 YCB objects) and "object-pose" (37 object-pose classes).
Sensor sets: layout.SENSOR_SETS ("all" leaves the temperatures out).
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..baselines.inputs import (
    BASELINE_RATE_HZ,
    channel_names,
    kind_columns,
    raw_channels,
    stream_channel_names,
    stream_channels,
)
from ..dataset import DatasetError, open_dataset
from ..dataset.spikes import load_spikes
from ..encoders import by_kind
from ..encoders.batch import encode_dataset
from ..encoders.trial import is_this_hand
from .names import DEFAULT_BIN_MS, TASKS  # noqa: F401 - re-exported


@dataclass
class Inputs:
    X: np.ndarray  # float32: (samples, channels, bins) spikes or (samples, time, channels) raw
    y: np.ndarray  # int64 class index of each sample
    classes: list  # class names
    channels: list  # input channel names, in X's channel order
    spec: dict  # how X was made: what a model file records to rebuild it
    groups: list = field(default_factory=list)  # each channel's neuron group (spikes only)


def label_kind(task):
    try:
        return TASKS[task]
    except KeyError:
        raise DatasetError("unknown task %r (one of %s)" % (task, ", ".join(TASKS))) from None


class Source:
    """Data on disk, opened once; spike encodings and raw grids are computed on first use
    and kept (an evaluation asks for the same encoding many times)."""

    def __init__(self, path, encode_workers=None, progress=None, calibration=None):
        self.path = Path(path)
        self.encode_workers = encode_workers
        self.progress = progress
        self.calibration = calibration  # of the by-kind encoder (None: fitted when needed)
        self._spikes = {}
        self._raw = {}
        if self.path.is_dir():
            self.dataset, self.tensor = open_dataset(self.path), None
        else:
            self.dataset, self.tensor = None, load_spikes(self.path)

    def _labels(self, task):
        kind = label_kind(task)
        if self.dataset is not None:
            sets = self.dataset.label_sets
            if kind not in sets:
                raise DatasetError("%s has no %r labels" % (self.path, kind))
            names = sets[kind]
            ids = np.array([names.index(e["labels"][kind]) if e["labels"].get(kind) else -1
                            for e in self.dataset.entries], dtype=np.int64)  # fmt: skip
        else:
            ids, names = self.tensor.label_ids(kind), self.tensor.label_sets[kind]
        if (ids < 0).all():
            raise DatasetError("%s: no sample has an %r label" % (self.path, kind))
        # the classes are the labels that occur, in the label set's order: a recording of
        # five objects trains a five-class network
        used = sorted(set(ids[ids >= 0].tolist()))
        index = np.full(len(names), -1, dtype=np.int64)
        index[used] = np.arange(len(used))
        return np.where(ids >= 0, index[np.maximum(ids, 0)], -1), [names[k] for k in used]

    def labels(self, task):
        """(class index of each labelled sample, class names), in the order of inputs()."""
        ids, names = self._labels(task)
        return ids[ids >= 0], names

    def spike_tensor(self, bin_ms):
        """The SpikeTensor at bin_ms (None: the file's own bin width; 20 ms for a folder)."""
        if self.tensor is not None:
            return self._rebinned(bin_ms)
        bin_ms = 20.0 if bin_ms is None else float(bin_ms)
        if bin_ms not in self._spikes:
            self._spikes[bin_ms] = encode_dataset(self.dataset, bin_ms, self.encode_workers,
                                                  progress=self.progress,
                                                  calibration=self.calibration)  # fmt: skip
            self.calibration = self._spikes[bin_ms].meta.get("encoding")
        return self._spikes[bin_ms]

    def _rebinned(self, bin_ms):
        t = self.tensor
        if bin_ms is None or abs(bin_ms - t.bin_ms) < 1e-9:
            return t
        factor = bin_ms / t.bin_ms
        if abs(factor - round(factor)) > 1e-9 or round(factor) < 1:
            raise DatasetError("%s has %g ms bins: --bin-ms must be a whole multiple of it"
                               % (self.path, t.bin_ms))  # fmt: skip
        if bin_ms not in self._spikes:
            k = int(round(factor))
            n, c, bins = t.spikes.shape
            padded = np.zeros((n, c, -(-bins // k) * k), dtype=np.uint16)
            padded[..., :bins] = t.spikes
            counts = np.minimum(padded.reshape(n, c, -1, k).sum(-1), 255).astype(np.uint8)
            self._spikes[bin_ms] = type(t)(counts, -(-t.lengths // k), bin_ms, t.channels,
                                           t.groups, t.label_sets, t.labels, t.meta)  # fmt: skip
        return self._spikes[bin_ms]

    def spikes(self, task, sensors="all", bin_ms=None):
        """Inputs for the SNN: (samples, channels, bins) spike counts as float32."""
        ids, names = self._labels(task)
        t = self.spike_tensor(bin_ms)
        channels = t.channel_indices(sensors)
        keep = ids >= 0
        X = t.spikes[keep][:, channels].astype(np.float32)
        if not X.any():
            raise DatasetError(self._no_spikes(sensors))
        # "spikes": this hand's encoders on a dataset folder (what live input gives);
        # "spike-tensor": a file's channels, whatever encoded them
        kind = "spikes" if self.tensor is None else "spike-tensor"
        spec = {"input": kind, "sensors": sensors, "bin_ms": t.bin_ms, "bins": X.shape[2]}
        if t.meta.get("encoding") is not None:  # how another hand's streams were encoded
            spec["encoding"] = t.meta["encoding"]
        return Inputs(X, ids[keep], names, [t.channels[k] for k in channels], spec,
                      [t.groups[k] for k in channels])  # fmt: skip

    def _no_spikes(self, sensors):
        """Why training would learn nothing: the inputs hold no spike at all."""
        if self.tensor is not None:
            return "%s: no spikes in its %s channels" % (self.path, sensors)
        streams = ", ".join(sorted(self.dataset.manifest["streams"]))
        return ("%s: its streams (%s) give no spikes to the input neurons of %s"
                % (self.path, streams, sensors))  # fmt: skip

    def raw(self, task, sensors="all"):
        """Inputs for the baselines: raw channels on the 350 Hz grid (a folder), or the spike
        counts time-major (a spike-tensor file)."""
        if self.tensor is not None:
            inputs = self.spikes(task, sensors)
            inputs.X = np.ascontiguousarray(inputs.X.transpose(0, 2, 1))
            inputs.spec["input"] = "spikes-time-major"
            return inputs
        ids, names = self._labels(task)
        keep = np.flatnonzero(ids >= 0)
        if sensors not in self._raw:
            self._raw[sensors] = self._raw_grid(sensors)
        X, channels, duration = self._raw[sensors]
        spec = {
            "input": "raw",
            "sensors": sensors,
            "rate_hz": BASELINE_RATE_HZ,
            "duration_s": duration,
        }
        # every trial labelled (the usual case): the grid itself, shared by both tasks'
        # inputs rather than copied (it is the largest array of an evaluation)
        X = X if len(keep) == len(X) else X[keep]
        return Inputs(X, ids[keep], names, channels, spec)

    def _raw_grid(self, sensors):
        """(X, channel names, duration) of every trial on the common grid."""
        trials = [self.dataset.load(int(i)) for i in range(len(self.dataset))]
        described = self.dataset.manifest["streams"]
        try:
            if is_this_hand(described):
                duration = max(trial.duration_s for trial in trials)
                X = np.stack([raw_channels(trial, sensors, duration_s=duration)
                              for trial in trials])  # fmt: skip
                return X, channel_names(trials[0], sensors), duration
            columns = kind_columns(described, sensors)
            duration = max(by_kind.duration_s(trial) for trial in trials)
            X = np.stack([stream_channels(trial, columns, duration_s=duration)
                          for trial in trials])  # fmt: skip
            return X, stream_channel_names(described, columns), duration
        except ValueError as error:
            raise DatasetError("%s: %s" % (self.path, error)) from None

    def inputs(self, model, task, sensors="all", bin_ms=None):
        if model == "snn":
            return self.spikes(task, sensors, bin_ms)
        return self.raw(task, sensors)
