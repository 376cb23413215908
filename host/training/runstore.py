"""An evaluation's output folder, written run by run so that an interrupted evaluation loses
only the runs that were still training:

    OUT/evaluation.json        what every run's result depends on: the dataset's content hash,
                               the training options, the split fraction and base seed, the
                               neurohand version and its code's hash (code_hash). A second
                               evaluation into OUT must match it
    OUT/runs/MODEL_TASK_SENSORS_rREPEAT.json
                               one finished run (runs.run_job's result), written
                               atomically (a temporary file, fsync, rename) as the run ends
    OUT/results.json           the tables over the runs of the last completed evaluation

What is not in evaluation.json is free to change between invocations: the models, tasks,
--ablation and --repeats choose which runs make the tables (a run already in OUT is reused,
one that is missing is trained), and --workers, --threads, --ray and --device choose where
runs train (each run's file records its device and threads).
"""

import hashlib
import json
from pathlib import Path

from ..atomicfile import atomic_file

FORMAT = "neurohand-evaluation"
VERSION = 1


class StoreError(Exception):
    """OUT cannot take this evaluation (another configuration, an unreadable run file)."""


def data_hash(path):
    """SHA-256 of the data's content: a spike-tensor file's bytes, or a dataset folder's
    manifest and every trial file it lists, in its order."""
    path = Path(path)
    digest = hashlib.sha256()
    files = [path]
    if path.is_dir():
        manifest = path / "manifest.json"
        files = [manifest] + [path / t["file"] for t in json.loads(manifest.read_text())["trials"]]
    for name in files:
        digest.update(name.name.encode() + b"\0")
        with open(name, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


SOURCE_SUFFIXES = (".py", ".c", ".h")


def code_hash(roots=None):
    """SHA-256 of the code a run's result depends on: every .py, .c and .h file of the
    installed neurohand package and of its firmware (whose spindle model the host's encoder
    runs), by path within each folder. A version number alone does not change when a
    checkout's code does, and a run trained by other code is not comparable. roots: {label:
    folder} to hash instead (tests)."""
    if roots is None:
        from ..board.firmware_bundle import FIRMWARE

        roots = {"neurohand": Path(__file__).resolve().parents[1], "firmware": Path(FIRMWARE)}
    files = {}
    for label, root in roots.items():
        for path in Path(root).rglob("*"):
            if path.suffix in SOURCE_SUFFIXES and "__pycache__" not in path.parts:
                files.setdefault(path.resolve(), label + "/" + path.relative_to(root).as_posix())
    digest = hashlib.sha256()
    for path, name in sorted(files.items(), key=lambda item: item[1]):
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _atomic_write(path, text):
    with atomic_file(path, "w") as f:
        f.write(text)


class RunStore:
    """The output folder of one evaluation configuration."""

    def __init__(self, folder, configuration):
        self.folder = Path(folder)
        self.configuration = json.loads(json.dumps(configuration))  # as it reads back
        self.runs_folder = self.folder / "runs"

    def open(self):
        """Create OUT, or check that it holds this configuration; returns self."""
        header = self.folder / "evaluation.json"
        wanted = {"format": FORMAT, "version": VERSION, "configuration": self.configuration}
        try:
            self.runs_folder.mkdir(parents=True, exist_ok=True)
            if header.exists():
                self._check(header, wanted)
            else:
                _atomic_write(header, json.dumps(wanted, indent=1) + "\n")
        except OSError as error:
            raise StoreError("cannot use %s: %s" % (self.folder, error)) from None
        return self

    def _check(self, header, wanted):
        try:
            found = json.loads(header.read_text())
        except ValueError:
            raise StoreError("%s is not an evaluation's header: remove it, or choose another "
                             "output folder" % header) from None  # fmt: skip
        if found.get("format") != FORMAT or found.get("version") != VERSION:
            raise StoreError("%s is not a version %d evaluation folder" % (self.folder, VERSION))
        there = found.get("configuration", {})
        changed = sorted(k for k in set(there) | set(self.configuration)
                         if there.get(k) != self.configuration.get(k))  # fmt: skip
        if changed:
            what = "; ".join("%s: %s there, %s now" % (k, _short(there.get(k)),
                                                       _short(self.configuration.get(k)))
                             for k in changed)  # fmt: skip
            raise StoreError("%s holds runs of another configuration (%s): its runs would not "
                             "be comparable; choose another output folder, or remove it to "
                             "start again" % (self.folder, what))  # fmt: skip

    def done(self, names):
        """{name: result} of the named runs already in OUT."""
        results = {}
        for name in names:
            path = self.runs_folder / (name + ".json")
            if not path.exists():
                continue
            try:
                results[name] = json.loads(path.read_text())
            except (ValueError, OSError) as error:
                raise StoreError("%s is not a run's result (%s): remove it to train that run "
                                 "again" % (path, error)) from None  # fmt: skip
        return results

    def save(self, name, result):
        _atomic_write(self.runs_folder / (name + ".json"), json.dumps(result) + "\n")

    def save_results(self, results):
        _atomic_write(self.folder / "results.json", json.dumps(results, indent=1) + "\n")


def _short(value):
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 24 else text[:12] + "..." + text[-8:]
