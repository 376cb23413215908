"""neurohand dataset info|check|split DIR: what a dataset folder holds, whether all of it
reads, and a held-out part of it.

info prints the manifest's summary (trials, classes, streams) without opening the trials;
check loads and validates every trial and stops at the first one that does not read; split
writes two dataset folders, a stratified part of the trials of each class (the evaluation's
own split: training.evaluate.split) and the rest, with the trial files copied unchanged and
every other file of the folder (a README, a licence) copied into both.
"""

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..atomicfile import copy_file
from ..dataset import DatasetError, open_dataset
from ..dataset.manifest import MANIFEST, write_manifest
from . import summary
from .common import CliError, cannot_write, print_json


def register(subparsers):
    p = subparsers.add_parser(
        "dataset",
        help=summary("dataset"),
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    info = sub.add_parser("info", help="trials, label classes and streams of a dataset")
    info.add_argument("dir", metavar="DIR", help="the dataset folder")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=run_info)
    check = sub.add_parser("check", help="load and validate every trial of a dataset")
    check.add_argument("dir", metavar="DIR", help="the dataset folder")
    check.add_argument("--no-progress", action="store_true")
    check.set_defaults(func=run_check)
    split = sub.add_parser("split", help="a stratified held-out part of a dataset, and the rest")
    split.add_argument("dir", metavar="DIR", help="the dataset folder")
    split.add_argument("--out", nargs=2, required=True, metavar=("TRAIN", "HELD_OUT"),
                       help="the two folders to write (new or empty)")  # fmt: skip
    split.add_argument("--held-out", type=float, default=0.3, metavar="FRACTION",
                       help="the share of each class held out (0.3, the evaluation's)")  # fmt: skip
    split.add_argument("--by", default="object", metavar="LABEL",
                       help="the label kind to stratify by (object)")  # fmt: skip
    split.add_argument("--seed", type=int, default=0)
    split.set_defaults(func=run_split)


def _open(path):
    try:
        return open_dataset(path)
    except DatasetError as error:
        raise CliError(str(error)) from None


def run_info(args):
    info = _open(args.dir).info()
    if args.json:
        print_json(info)
    else:
        _print_info(info)
    return 0


def _print_info(info):
    print("%s: %s, %d trials" % (info["path"], info["name"] or "(no name)", info["n_trials"]))
    print(
        "classes: %d objects, %d object-pose, %d materials"
        % (info["n_classes_object"], info["n_classes_object_pose"], info["n_materials"])
    )
    for kind, counts in info["trials_per_label"].items():
        print("  %s: %s" % (kind, ", ".join("%s %d" % item for item in counts.items())))
    print("streams:")
    for name, s in info["modalities"].items():
        print(
            "  %-16s %4d channels %8g Hz%s"
            % (name, s["channels"], s["rate_hz"], ", event driven" if s["event_driven"] else "")
        )


def run_check(args):
    dataset = _open(args.dir)
    samples = {}
    duration = 0.0
    indices = tqdm(
        range(len(dataset)), desc="check", unit="trial", disable=True if args.no_progress else None
    )
    for index in indices:
        try:
            trial = dataset.load(index)
        except DatasetError as error:
            indices.close()
            raise CliError(str(error)) from None
        duration += trial.duration_s
        for name, stream in trial.streams.items():
            samples[name] = samples.get(name, 0) + len(stream.t)
    print(
        "%s: all %d trials read and valid, %.1f s of recordings; samples: %s"
        % (args.dir, len(dataset), duration, _counts(samples))
    )
    unlisted = _unlisted_trial_files(dataset)
    if unlisted:
        print(
            "note: %d trial files are not in the manifest (left by an interrupted write?): %s"
            % (len(unlisted), ", ".join(unlisted[:4]) + (" ..." if len(unlisted) > 4 else ""))
        )
    return 0


def run_split(args):
    from ..training.evaluate import split  # (with sklearn: only for this action)

    if not 0 < args.held_out < 1:
        raise CliError("--held-out must be between 0 and 1")
    dataset = _open(args.dir)
    outs = [Path(p) for p in args.out]
    for out in outs:
        if out.resolve() == dataset.path.resolve() or (out.exists() and any(out.iterdir())):
            raise CliError("%s: the folder to write must be new or empty" % out)
    labelled = [i for i, e in enumerate(dataset.entries) if e["labels"].get(args.by)]
    if not labelled:
        raise CliError("%s: no trial has a label of kind %r" % (args.dir, args.by))
    names = sorted({dataset.entries[i]["labels"][args.by] for i in labelled})
    y = np.array([names.index(dataset.entries[i]["labels"][args.by]) for i in labelled])
    try:
        keep, held = split(y, 1.0 - args.held_out, args.seed)
    except ValueError as error:
        raise CliError("%s: %s" % (args.dir, error)) from None
    listed = {e["file"] for e in dataset.entries}
    extras = [p for p in dataset.path.iterdir()
              if p.is_file() and p.name != MANIFEST and p.name not in listed]  # fmt: skip
    for out, part in zip(outs, (keep, held)):
        _write_part(dataset, [labelled[k] for k in part], out, extras, args)
        print("%s: %d trials" % (out, len(part)))
    return 0


def _write_part(dataset, indices, out, extras, args):
    """A dataset folder of the given trials, their files copied unchanged."""
    manifest = dict(dataset.manifest)
    manifest["trials"] = [dataset.entries[i] for i in indices]
    manifest["generator"] = {"name": "neurohand dataset split", "from": str(dataset.path),
                             "by": args.by, "held_out": args.held_out, "seed": args.seed,
                             "source_generator": dataset.manifest.get("generator")}  # fmt: skip
    try:
        out.mkdir(parents=True, exist_ok=True)
        for path in extras + [dataset.path / dataset.entries[i]["file"] for i in indices]:
            copy_file(path, out / path.name)
        write_manifest(out, manifest)
    except OSError as error:
        raise cannot_write(out, error) from None


def _counts(samples):
    return ", ".join("%s %d" % item for item in samples.items()) or "none"


def _unlisted_trial_files(dataset):
    listed = {Path(e["file"]).name for e in dataset.entries}
    return sorted(p.name for p in dataset.path.glob("*.npz") if p.name not in listed)
