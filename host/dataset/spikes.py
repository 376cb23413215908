"""Pre-encoded spike tensors: trials as binned spike counts, what the spiking classifier trains
on. `neurohand encode` writes one from a dataset folder; other event-based tactile datasets
can be brought in by writing the same file.

encoders/batch.py encodes a dataset folder into one.

A spike-tensor file is a NumPy .npz archive (read with allow_pickle=False) holding

    spikes          uint8 (samples, channels, bins): spike counts of each bin, zero after a
                    sample's own length
    lengths         int64 (samples,): each sample's number of valid bins
    labels.<kind>   int64 (samples,): index into the meta's label_sets[kind], -1 if none
    meta            uint8: UTF-8 JSON {"format": "neurohand-spike-tensor", "version": 1,
                    "bin_ms": w, "channels": [name per channel], "groups": [group per
                    channel], "label_sets": {kind: [names]}, and free metadata ("source", ...)}

Groups name the sensor modality of each channel; this hand's are those of
encoders/trial.py (fingertip, skin-force, skin-accel, skin-temp, proprio), which the
--sensors choices of training select. Other groups are kept and are part of "all".

Binning: the spikes of [k w, (k + 1) w) with w = bin_ms count in bin k (bin_index), a count
rather than 0/1, so a neuron firing faster than 1 / w keeps its information; counts are
clipped to 255 (uint8).
"""

import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field

import numpy as np

from ..atomicfile import atomic_file
from ..layout import SENSOR_SETS, select
from .archive import check_npz
from .trial import DatasetError

SPIKES_FORMAT = "neurohand-spike-tensor"
SPIKES_VERSION = 1
EXCLUDED_FROM_ALL = ("skin-temp",)  # the paper leaves temperature out of object recognition


@dataclass
class SpikeTensor:
    spikes: np.ndarray
    lengths: np.ndarray
    bin_ms: float
    channels: list
    groups: list
    label_sets: dict
    labels: dict
    meta: dict = field(default_factory=dict)

    def __len__(self):
        return self.spikes.shape[0]

    def label_ids(self, kind):
        if kind not in self.labels:
            raise DatasetError(
                "no %r labels (this data has %s)" % (kind, ", ".join(self.labels) or "none")
            )
        return self.labels[kind]

    def channel_indices(self, sensors):
        """Channels of a sensor set: "all" (every group but the temperatures), one of
        layout.SENSOR_SETS, or a group of this data (another hand's stream)."""
        if sensors == "all":
            return [k for k, g in enumerate(self.groups) if g not in EXCLUDED_FROM_ALL]
        if sensors in self.groups and sensors not in SENSOR_SETS:
            return [k for k, g in enumerate(self.groups) if g == sensors]
        if sensors not in SENSOR_SETS:
            known = list(SENSOR_SETS) + list(dict.fromkeys(self.groups))
            raise DatasetError("unknown sensor set %r (this data has %s)"
                               % (sensors, ", ".join(dict.fromkeys(known))))  # fmt: skip
        indices = select(self.groups, sensors)
        if not indices:
            raise DatasetError("no channels of sensor set %r in this data" % sensors)
        return indices


BIN_EDGE = 1e-9  # tolerance of the division t / w at a bin edge, in bins


def bin_index(time_s, bin_ms, t0_s=0.0):
    """Bin of each time: floor((t - t0) / w); a time on an edge within float error (a 1 ms
    step at 2.32 s, 2.32 / 0.04 = 57.999...) opens the next bin, as the step starting there
    does. Offline binning and the live binner both use this."""
    t = np.asarray(time_s, dtype=np.float64)
    return np.floor((t - t0_s) * (1000.0 / bin_ms) + BIN_EDGE).astype(np.int64)


def bin_spikes(neuron, time_s, n_neurons, n_bins, bin_ms):
    """(n_neurons, n_bins) uint8 spike counts per bin (module docstring); spikes past the last
    bin are dropped."""
    k = bin_index(time_s, bin_ms)
    keep = (k >= 0) & (k < n_bins)
    index = np.asarray(neuron, dtype=np.int64)[keep] * n_bins + k[keep]
    counts = np.bincount(index, minlength=n_neurons * n_bins)
    return np.minimum(counts, 255).astype(np.uint8).reshape(n_neurons, n_bins)


def save_spikes(path, tensor):
    """Write atomically (a temporary file in the same folder, then a rename)."""
    path = os.fspath(path)
    meta = dict(tensor.meta)
    meta.update(
        format=SPIKES_FORMAT, version=SPIKES_VERSION, bin_ms=float(tensor.bin_ms),
        channels=list(tensor.channels), groups=list(tensor.groups),
        label_sets={k: list(v) for k, v in tensor.label_sets.items()},
    )  # fmt: skip
    arrays = {
        "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
        "spikes": np.ascontiguousarray(tensor.spikes, dtype=np.uint8),
        "lengths": np.asarray(tensor.lengths, dtype=np.int64),
    }
    for kind, ids in tensor.labels.items():
        arrays["labels." + kind] = np.asarray(ids, dtype=np.int64)
    with atomic_file(path) as f:
        np.savez_compressed(f, **arrays)


def _fail(path, message):
    raise DatasetError("%s: %s" % (path, message))


def load_spikes(path):
    """Read a spike-tensor file; DatasetError naming the file for anything malformed."""
    if not os.path.exists(path):
        _fail(path, "no such file or dataset folder")
    if not zipfile.is_zipfile(path):
        _fail(path, "not a spike-tensor file (an .npz archive from neurohand encode)")
    check_npz(path, lambda message: _fail(path, "not a readable spike-tensor file (%s)" % message))
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except FileNotFoundError:
        _fail(path, "no such file")
    # zlib.error: a damaged deflate stream; NotImplementedError / RuntimeError: zipfile's
    # answers to some damaged headers (an "unsupported" method, an "encrypted" member).
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError,
            RuntimeError) as error:  # fmt: skip
        _fail(path, "not a readable spike-tensor file (%s)" % str(error).split("\n")[0])
    try:
        meta = json.loads(bytes(arrays["meta"]).decode())
    except (KeyError, ValueError, UnicodeDecodeError):
        _fail(path, "no readable meta")
    if not isinstance(meta, dict):
        _fail(path, "the meta must be a JSON object")
    if meta.get("format") != SPIKES_FORMAT or meta.get("version") != SPIKES_VERSION:
        _fail(path, "not a %s version %d file" % (SPIKES_FORMAT, SPIKES_VERSION))
    spikes, lengths = arrays.get("spikes"), arrays.get("lengths")
    if spikes is None or spikes.ndim != 3 or spikes.dtype != np.uint8:
        _fail(path, "spikes must be a uint8 (samples, channels, bins) array")
    n, c, bins = spikes.shape
    if lengths is None or lengths.shape != (n,) or (lengths < 0).any() or (lengths > bins).any():
        _fail(path, "lengths must be (samples,) within 0..bins")
    channels, groups = meta.get("channels"), meta.get("groups")
    if not isinstance(channels, list) or len(channels) != c or not isinstance(groups, list) \
            or len(groups) != c:  # fmt: skip
        _fail(path, "the meta must name the %d channels and their groups" % c)
    label_sets = meta.get("label_sets") or {}
    if not isinstance(label_sets, dict) or not all(
        isinstance(v, list) for v in label_sets.values()
    ):
        _fail(path, "label_sets must map each kind to a list of names")
    labels = {}
    for kind, names in label_sets.items():
        ids = arrays.get("labels." + kind)
        if ids is None or ids.shape != (n,) or ids.dtype.kind not in "iu" or (ids < -1).any() \
                or (ids >= len(names)).any():  # fmt: skip
            _fail(path, "labels.%s must be (samples,) indices into its label set" % kind)
        labels[kind] = ids.astype(np.int64)
    bin_ms = meta.get("bin_ms")
    if isinstance(bin_ms, bool) or not isinstance(bin_ms, (int, float)) or not bin_ms > 0:
        _fail(path, "bin_ms must be a number > 0")
    known = ("format", "version", "bin_ms", "channels", "groups", "label_sets")
    free = {k: v for k, v in meta.items() if k not in known}
    return SpikeTensor(spikes, lengths.astype(np.int64), float(meta["bin_ms"]), channels,
                       groups, label_sets, labels, free)  # fmt: skip


def describe(tensor):
    """A short summary dict of a spike tensor."""
    by_group = {}
    for g in tensor.groups:
        by_group[g] = by_group.get(g, 0) + 1
    return {
        "samples": len(tensor), "channels": len(tensor.channels), "bins": tensor.spikes.shape[2],
        "bin_ms": tensor.bin_ms, "groups": by_group,
        "label_sets": {k: len(v) for k, v in tensor.label_sets.items()},
    }  # fmt: skip
