"""A dataset folder: manifest.json and one trial file per trial (trial.py).

    manifest.json   {"format": "neurohand-dataset", "version": 1, "name": ...,
                     "label_sets": {kind: [names]},      e.g. object, pose, object_pose,
                                                         material: the ids are the indices
                     "streams": {name: {channels, units, kinds, rate_hz, event_driven}},
                                                         kinds: what each channel measures
                                                         (kinds.py), optional
                     "generator": {...},                 who or what made it, seed, version
                     "trials": [{"file": "trial-00001.npz", "labels": {...}}, ...]}

The manifest is written atomically, after the trials it lists: a crash leaves trial files
the manifest does not know, never a manifest pointing at a half-written trial.
"""

import json
from pathlib import Path

from ..atomicfile import atomic_file
from . import schema
from .trial import DatasetError, read_trial, write_trial

DATASET_FORMAT = "neurohand-dataset"
DATASET_VERSION = 1
MANIFEST = "manifest.json"


def _write_json_atomically(path, obj):
    with atomic_file(path, "w") as f:  # a failed write leaves the old manifest, no debris
        json.dump(obj, f, indent=1)


def write_manifest(folder, manifest):
    """Write a dataset's manifest.json into folder, atomically."""
    _write_json_atomically(Path(folder) / MANIFEST, manifest)


def trial_file_name(index):
    return "trial-%05d.npz" % index


class DatasetWriter:
    """Writes a dataset: add(trial) (or add_written(file, labels) for a trial a worker
    process wrote with write_trial), then close() writes the manifest. The manifest is also
    rewritten every `checkpoint` trials."""

    def __init__(self, path, name, label_sets, streams, generator, checkpoint=100):
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.manifest = {
            "format": DATASET_FORMAT,
            "version": DATASET_VERSION,
            "name": name,
            "label_sets": label_sets,
            "streams": streams,
            "generator": generator,
            "trials": [],
        }
        self.checkpoint = checkpoint

    def next_file(self):
        """The first trial file name after the listed trials that neither the manifest
        lists nor the folder holds: adding a trial never overwrites a file, whatever the
        folder holds (a trial removed from the manifest by hand, a stray file)."""
        listed = {t["file"] for t in self.manifest["trials"]}
        index = len(listed) + 1
        while trial_file_name(index) in listed or (self.path / trial_file_name(index)).exists():
            index += 1
        return trial_file_name(index)

    def add(self, trial):
        file = self.next_file()
        write_trial(self.path / file, trial)
        self.add_written(file, trial.labels)

    def add_written(self, file, labels):
        self.manifest["trials"].append({"file": file, "labels": labels})
        if len(self.manifest["trials"]) % self.checkpoint == 0:
            self.flush()

    def flush(self):
        _write_json_atomically(self.path / MANIFEST, self.manifest)

    def close(self):
        self.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _check_streams(path, described, trial):
    """A trial's streams must be ones the manifest describes, with the same channels; a
    trial may lack a stream (a sensor that recorded nothing)."""
    for name, stream in trial.streams.items():
        if name not in described:
            raise DatasetError("%s: stream %r is not in the manifest" % (path, name))
        listed = list(described[name].get("channels", []))
        if listed != stream.channels:
            raise DatasetError(
                "%s: stream %r has channels %s, the manifest %s"
                % (path, name, _short(stream.channels), _short(listed))
            )


def _short(names, shown=4):
    more = ", ..." if len(names) > shown else ""
    return "[%s%s] (%d)" % (", ".join(names[:shown]), more, len(names))


class Dataset:
    def __init__(self, path, manifest):
        self.path = Path(path)
        self.manifest = manifest
        self.label_sets = manifest["label_sets"]
        self.entries = manifest["trials"]

    def __len__(self):
        return len(self.entries)

    def load(self, index):
        """Trial `index`, validated against the manifest's label sets and streams."""
        entry = self.entries[index]
        trial = read_trial(self.path / entry["file"], self.label_sets)
        if trial.labels != entry["labels"]:
            raise DatasetError(
                "%s: labels %s differ from the manifest's %s"
                % (self.path / entry["file"], trial.labels, entry["labels"])
            )
        _check_streams(self.path / entry["file"], self.manifest["streams"], trial)
        return trial

    def __iter__(self):
        for index in range(len(self)):
            yield self.load(index)

    def label_ids(self, kind):
        """Per trial, the id (index in the manifest's label set) of its `kind` label."""
        names = self.label_sets[kind]
        return [names.index(e["labels"][kind]) for e in self.entries]

    def info(self):
        sets = self.label_sets
        used = {
            kind: sorted({e["labels"].get(kind) for e in self.entries} - {None}) for kind in sets
        }
        return {
            "path": str(self.path),
            "name": self.manifest.get("name"),
            "n_trials": len(self.entries),
            "n_classes_object": len(used.get("object", [])),
            "n_classes_object_pose": len(used.get("object_pose", [])),
            "n_materials": len(used.get("material", [])),
            "trials_per_label": {
                kind: {
                    name: sum(e["labels"].get(kind) == name for e in self.entries) for name in names
                }  # fmt: skip
                for kind, names in used.items()
                if names
            },
            "modalities": modalities(self.manifest["streams"]),
            "generator": self.manifest.get("generator"),
        }


_QUANTITY_OF_UNIT = {"N": "force", "g": "acceleration", "C": "temperature"}


def modalities(streams):
    """Channel counts and rates per modality. A stream of several sources (the skin's cells)
    counts each source's channels, split by quantity: skin_force, skin_acceleration, ..."""
    out = {}
    for name, s in streams.items():
        entry = {"rate_hz": s["rate_hz"], "event_driven": s.get("event_driven", False)}
        sources = s.get("sources")
        if not sources:
            out[name] = dict(entry, channels=len(s["channels"]))
            continue
        by_quantity = {}
        for unit in s.get("units", []):
            quantity = _QUANTITY_OF_UNIT.get(unit, unit)
            by_quantity[quantity] = by_quantity.get(quantity, 0) + len(sources)
        out[name] = dict(entry, channels=len(s["channels"]) * len(sources), sources=len(sources))
        for quantity, n in by_quantity.items():
            out["%s_%s" % (name, quantity)] = dict(entry, channels=n)
    return out


def open_dataset(path):
    """Open a dataset folder; DatasetError naming the file when the manifest is missing,
    unreadable or of another format, or lists a label outside its label sets."""
    path = Path(path)
    manifest_path = path / MANIFEST
    try:
        manifest = json.loads(manifest_path.read_text())
    except FileNotFoundError:
        raise DatasetError("%s: no such dataset (no %s)" % (path, MANIFEST)) from None
    except (OSError, ValueError, UnicodeDecodeError) as error:
        raise DatasetError("%s: not readable JSON (%s)" % (manifest_path, error)) from None
    if not isinstance(manifest, dict) or manifest.get("format") != DATASET_FORMAT:
        raise DatasetError("%s: not a %s manifest" % (manifest_path, DATASET_FORMAT))
    if manifest.get("version") != DATASET_VERSION or isinstance(manifest["version"], bool):
        raise DatasetError(
            "%s: dataset format version %r (this neurohand reads the number %d)"
            % (manifest_path, manifest.get("version"), DATASET_VERSION)
        )
    wrong = schema.problem(manifest, schema.MANIFEST, "manifest")
    if wrong is not None:
        raise DatasetError("%s: %s" % (manifest_path, wrong))
    for entry in manifest["trials"]:
        for kind, value in entry["labels"].items():
            names = manifest["label_sets"].get(kind)
            if value is not None and (names is None or value not in names):
                raise DatasetError(
                    "%s: %s has unknown %s label %r" % (manifest_path, entry["file"], kind, value)
                )
    return Dataset(path, manifest)
