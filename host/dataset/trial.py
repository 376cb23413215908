"""One trial on disk: every sensor's raw samples with their own timestamps, labels, metadata.

A trial file is a NumPy .npz archive (a zip of .npy arrays, read with allow_pickle=False, so
loading never runs code from the file) holding

    meta               uint8: UTF-8 JSON {"format": "neurohand-trial", "version": 1,
                       "labels": {...}, "streams": {name: {"channels": [...], "units": [...],
                       "kinds": [...], "rate_hz": r, "event_driven": bool}}, and free
                       metadata (source, seed, generator version, ...); "kinds" (what each
                       channel measures: kinds.py) is optional
    <stream>.t         float64 (n,): sample times in seconds on the trial's clock (the host
                       clock, 0 near the trial's start), non-decreasing
    <stream>.values    float32 or float64 (n, channels), in the units of the meta
    <stream>.source    int32 (n,), only for streams that interleave several sources (the
                       skin cells): which one each row came from; the meta's "sources"
                       lists the ids

Streams of the paper's hand: "fingertip" (OptoForce, 12 channels, N, 350 Hz), "skin" (one
row per cell update: 3 forces N, 3 accelerations g, 2 temperatures C; source = cell id;
250 Hz, event driven), "stretch" (5 Bend Labs sensors x angle deg, stretch mm, 150 Hz);
other hands write what they have (the iCub import: "joints", "taxels"). Writing goes to a
temporary file in the same folder and is renamed into place, so a crash never leaves a
half-written trial.
"""

import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field

import numpy as np

from ..atomicfile import atomic_file
from . import schema
from .archive import check_npz

TRIAL_FORMAT = "neurohand-trial"
TRIAL_VERSION = 1
MAX_SPAN_S = 3600.0  # a trial is a grasp, not a day: and encoding grows with the span


class DatasetError(Exception):
    """A dataset or trial that cannot be read as written; str() names the file."""


@dataclass
class Stream:
    t: np.ndarray
    values: np.ndarray
    channels: list
    units: list
    rate_hz: float
    event_driven: bool = False
    source: np.ndarray | None = None
    sources: list | None = None  # the ids `source` may take (the skin's cell ids)
    kinds: list | None = None  # what each channel measures (dataset/kinds.py)

    def describe(self):
        out = {
            "channels": list(self.channels),
            "units": list(self.units),
            "rate_hz": float(self.rate_hz),
            "event_driven": bool(self.event_driven),
        }
        if self.sources is not None:
            out["sources"] = [int(x) for x in self.sources]
        if self.kinds is not None:
            out["kinds"] = list(self.kinds)
        return out


@dataclass
class Trial:
    labels: dict
    streams: dict
    meta: dict = field(default_factory=dict)

    @property
    def duration_s(self):
        ends = [float(s.t[-1]) for s in self.streams.values() if len(s.t)]
        return max(ends) if ends else 0.0


def write_trial(path, trial):
    """Write `trial` to `path` atomically (atomicfile: WriteError naming it on failure)."""
    path = os.fspath(path)
    meta = dict(trial.meta)
    meta.update(
        format=TRIAL_FORMAT,
        version=TRIAL_VERSION,
        labels=trial.labels,
        streams={name: s.describe() for name, s in trial.streams.items()},
    )
    arrays = {"meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)}
    for name, s in trial.streams.items():
        arrays[name + ".t"] = np.asarray(s.t, dtype=np.float64)
        arrays[name + ".values"] = np.asarray(s.values)
        if s.source is not None:
            arrays[name + ".source"] = np.asarray(s.source, dtype=np.int32)
    with atomic_file(path) as f:
        np.savez_compressed(f, **arrays)


def read_trial(path, label_sets=None):
    """Read and validate a trial file; DatasetError naming the file for anything wrong.
    With label_sets ({kind: [names]}), every label must be one of its set's names."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise DatasetError("%s: no such trial file" % path) from None
    except OSError as error:
        raise DatasetError("%s: not a readable trial (%s)" % (path, error)) from None
    if data[:2] == b"PK":  # an archive: checked before NumPy allocates what it declares

        def fail(message):
            raise DatasetError("%s: not a readable trial (%s)" % (path, message))

        check_npz(io.BytesIO(data), fail)
    try:
        archive = np.load(io.BytesIO(data), allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError("a single .npy array, not an archive")
        arrays = {name: archive[name] for name in archive.files}
    except FileNotFoundError:
        raise DatasetError("%s: no such trial file" % path) from None
    # zipfile answers some damaged headers with NotImplementedError (an "unsupported"
    # compression method or version) or RuntimeError (an "encrypted" member).
    except (
        OSError, ValueError, zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError,
        RuntimeError,
    ) as error:  # fmt: skip
        raise DatasetError("%s: not a readable trial (%s)" % (path, error)) from None
    try:
        meta = json.loads(bytes(arrays.pop("meta")).decode())
    except (KeyError, ValueError, UnicodeDecodeError):
        raise DatasetError("%s: no readable meta record" % path) from None
    _check(isinstance(meta, dict), path, "no readable meta record")
    _check(meta.get("format") == TRIAL_FORMAT, path, "not a %s file" % TRIAL_FORMAT)
    _check(
        meta.get("version") == TRIAL_VERSION and not isinstance(meta["version"], bool),
        path,
        "trial format version %r (this neurohand reads the number %d)"
        % (meta.get("version"), TRIAL_VERSION),
    )
    _check("labels" in meta, path, "labels missing")
    _check("streams" in meta, path, "stream descriptions missing")
    wrong = schema.problem(meta, schema.TRIAL_META, "meta")
    _check(wrong is None, path, wrong)
    labels = meta.pop("labels")
    described = meta.pop("streams")
    if label_sets is not None:
        for kind, value in labels.items():
            if value is None:
                continue
            known = label_sets.get(kind)
            _check(known is not None, path, "label kind %r is not in the manifest" % kind)
            _check(value in known, path, "unknown %s label %r" % (kind, value))
    streams = {name: _stream(path, name, d, arrays) for name, d in described.items()}
    return Trial(labels=labels, streams=streams, meta=meta)


def _stream(path, name, described, arrays):
    where = "stream %r" % name
    try:
        t = arrays[name + ".t"]
        values = arrays[name + ".values"]
    except KeyError as missing:
        raise DatasetError("%s: %s has no array %s" % (path, where, missing)) from None
    channels = described.get("channels", [])
    _check(t.ndim == 1 and t.dtype.kind == "f", path, where + ": times must be a float vector")
    _check(values.dtype.kind in "fiu", path, where + ": values must be numbers")
    _check(
        values.ndim == 2 and values.shape == (len(t), len(channels)),
        path,
        where + ": values of shape %s, expected (%d, %d)" % (values.shape, len(t), len(channels)),
    )
    _finite(path, where + ": times", t)
    _check(bool(np.all(np.diff(t) >= 0)), path, where + ": times go backwards")
    _check(
        len(t) == 0 or t[-1] - t[0] <= MAX_SPAN_S,
        path,
        where
        + ": spans %.3g s; a trial may span at most %g s"
        % (t[-1] - t[0] if len(t) else 0, MAX_SPAN_S),
    )
    if values.dtype.kind == "f":
        _finite(path, where + ": values", values)
    source = arrays.get(name + ".source")
    if source is not None:
        _check(source.shape == t.shape, path, where + ": one source id per row")
    return Stream(
        t=t,
        values=values,
        channels=list(channels),
        units=list(described.get("units", [])),
        rate_hz=float(described.get("rate_hz", 0.0)),
        event_driven=bool(described.get("event_driven", False)),
        source=source,
        sources=described.get("sources"),
        kinds=described.get("kinds"),
    )


def _finite(path, what, array):
    """NaN or infinite samples are an error, not something to train on: they silence a
    receptor for the rest of a trial and turn a network's weights to NaN."""
    bad = ~np.isfinite(array)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise DatasetError(
            "%s: %s: %d NaN or infinite (first in row %d); remove or interpolate them"
            % (path, what, int(bad.sum()), row)
        )


def _check(ok, path, message):
    if not ok:
        raise DatasetError("%s: %s" % (path, message))
