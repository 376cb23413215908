"""Pre-encoded spike tensors: trials as binned spike counts, what the spiking classifier trains
on. `neurohand encode` writes one from a dataset folder; other event-based tactile datasets
can be brought in by writing the same file.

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
"""

import json
import os
import zipfile
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..encoders import by_kind
from ..encoders import trial as trial_encoding
from ..encoders.hand import use_one_thread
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
        encoders.trial.SENSOR_SETS, or a group of this data (another hand's stream)."""
        if sensors == "all":
            return [k for k, g in enumerate(self.groups) if g not in EXCLUDED_FROM_ALL]
        if sensors in self.groups and sensors not in trial_encoding.SENSOR_SETS:
            return [k for k, g in enumerate(self.groups) if g == sensors]
        if sensors not in trial_encoding.SENSOR_SETS:
            known = list(trial_encoding.SENSOR_SETS) + list(dict.fromkeys(self.groups))
            raise DatasetError("unknown sensor set %r (this data has %s)"
                               % (sensors, ", ".join(dict.fromkeys(known))))  # fmt: skip
        indices = trial_encoding.select(self.groups, sensors)
        if not indices:
            raise DatasetError("no channels of sensor set %r in this data" % sensors)
        return indices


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
    tmp = path + ".tmp"
    try:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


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


def _encode_one(args):
    path, index, seed, calibration = args
    from .manifest import open_dataset  # in the worker process

    dataset = open_dataset(path)
    trial = dataset.load(index)
    try:
        if calibration is None:
            neuron, time_s = trial_encoding.trial_spikes(trial, seed=seed)
        else:
            neuron, time_s = by_kind.encode_trial(trial, calibration, seed=seed)
    except DatasetError as error:  # what the trial's meta gets wrong: name its file
        raise DatasetError("%s: %s" % (dataset.path / dataset.manifest["trials"][index]["file"],
                                       error)) from None  # fmt: skip
    duration = trial.duration_s if calibration is None else by_kind.duration_s(trial)
    return neuron.astype(np.int32), time_s, duration


def encoding_of(dataset, calibration=None):
    """(names, groups, calibration) of a dataset's input neurons: the paper's hand's
    (encoders/trial.py; calibration None), or by kind (encoders/by_kind.py) with the given
    calibration (a model's) or one fitted on the dataset's trials."""
    described = dataset.manifest["streams"]
    if trial_encoding.is_this_hand(described):
        return (*trial_encoding.input_neurons(), None)
    if calibration is None:
        calibration = by_kind.fit(dataset, described)
    by_kind.check_calibration(calibration, described)
    return (*by_kind.neurons(calibration), calibration)


def encode_dataset(dataset, bin_ms=20.0, workers=None, seed=0, progress=None, calibration=None):
    """Encode every trial of an opened dataset (manifest.Dataset) into a SpikeTensor with all
    input neurons (encoding_of); trial i's spindle draws use seed + i. workers: processes
    (default: the CPUs); progress: a callable taking the number of trials done. A stream
    encoded by kind that gives no spike in any trial is a DatasetError naming it."""
    names, groups, calibration = encoding_of(dataset, calibration)
    jobs = [(str(dataset.path), i, seed + i, calibration) for i in range(len(dataset))]
    workers = workers or min(len(jobs), os.cpu_count() or 1) or 1
    results = []
    if workers == 1:
        for job in jobs:
            results.append(_encode_one(job))
            if progress:
                progress(1)
    else:
        # one process per CPU, each encoding on one thread: no oversubscription
        pool = ProcessPoolExecutor(workers, initializer=use_one_thread)
        try:
            for result in pool.map(_encode_one, jobs, chunksize=8):
                results.append(result)
                if progress:
                    progress(1)
        finally:  # a failed trial ends the encoding now, not after every other trial
            pool.shutdown(cancel_futures=True)
    lengths = np.array([int(np.ceil(d * 1000.0 / bin_ms - 1e-9)) for _, _, d in results])
    n_bins = int(lengths.max()) if len(lengths) else 0
    spikes = np.zeros((len(results), len(names), n_bins), dtype=np.uint8)
    for k, (neuron, time_s, _) in enumerate(results):
        spikes[k, :, : lengths[k]] = trial_encoding.bin_spikes(
            neuron, time_s, len(names), int(lengths[k]), bin_ms
        )
    labels = {}
    for kind, kind_names in dataset.label_sets.items():
        labels[kind] = np.array(
            [kind_names.index(e["labels"][kind]) if e["labels"].get(kind) else -1
             for e in dataset.entries], dtype=np.int64,
        )  # fmt: skip
    meta = {"source": str(dataset.path), "seed": seed}
    if calibration is not None:
        meta["encoding"] = calibration
        _check_every_stream_spikes(spikes, groups)
    return SpikeTensor(spikes, lengths, float(bin_ms), names, groups,
                       dict(dataset.label_sets), labels, meta)  # fmt: skip


def _check_every_stream_spikes(spikes, groups):
    groups = np.asarray(groups)
    for group in dict.fromkeys(groups.tolist()):
        if not spikes[:, groups == group].any():
            raise DatasetError("stream %r gives no spikes in any trial: its channels do not "
                               "change (see its kinds and values)" % group)  # fmt: skip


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
