"""neurohand material --data DIR: the paper's thermal material experiment on a dataset."""

import json

from tqdm import tqdm

from ..atomicfile import writing
from ..dataset import DatasetError, open_dataset
from ..training import material
from . import summary
from .common import CliError, cannot_write, output_path, print_json


def register(subparsers):
    p = subparsers.add_parser(
        "material",
        help=summary("material"),
        description=__doc__,
    )
    p.add_argument("--data", required=True, metavar="DIR", help="a dataset with material labels")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON to OUT (- for stdout)")
    p.add_argument("--plot", metavar="OUT.png", help="the feature scatter with decision regions")
    p.add_argument("--seed", type=int, default=0, help="of the 70/30 splits")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def _features(dataset, progress):
    rows, labels, files = [], [], []
    indices = [i for i, e in enumerate(dataset.entries) if e["labels"].get("material")]
    for index in tqdm(indices, desc="features", unit="trial", disable=not progress):
        try:
            trial = dataset.load(index)
            rows.append(material.trial_features(trial))
        except ValueError as error:
            raise CliError("%s: %s" % (dataset.entries[index]["file"], error)) from None
        labels.append(trial.labels["material"])
        files.append(dataset.entries[index]["file"])
    return rows, labels, files


def run(args):
    for path in (args.plot, None if args.json == "-" else args.json):
        if path:
            output_path(path)  # before the features, not after
    try:
        dataset = open_dataset(args.data)
        rows, labels, files = _features(dataset, not args.no_progress)
    except DatasetError as error:
        raise CliError(str(error)) from None
    materials = [m for m in dataset.label_sets.get("material", []) if m in set(labels)]
    if len(materials) < 2:
        raise CliError("%s: needs trials of at least two materials" % args.data)
    if min(labels.count(m) for m in materials) < 2:
        raise CliError("%s: needs at least two trials of every material" % args.data)
    needed = material.trials_needed(len(materials))
    if len(rows) < needed:
        raise CliError(
            "%s: %d trials of %d materials; the 70/30 splits need at least %d, to "
            "put every material on both sides" % (args.data, len(rows), len(materials), needed)
        )
    result = {
        "n_trials": len(rows),
        "materials": materials,
        "accuracy_with_differentiator": material.evaluate(
            material.feature_matrix(rows, material.FEATURES_WITH), labels, materials, args.seed
        ),
        "accuracy_without_differentiator": material.evaluate(
            material.feature_matrix(rows, material.FEATURES_WITHOUT), labels, materials, args.seed
        ),
        "trials_with_silent_differentiator": sum(r.differentiator_spikes == 0 for r in rows),
        "silent_channels_handling": "a channel with fewer than two output spikes counts its "
        "MISI as the recording's duration (a censored interval)",
        "trials": [dict(file=f, material=m, **vars(r)) for f, m, r in zip(files, labels, rows)],
    }
    if args.plot:
        try:
            material.plot_features(rows, labels, materials, args.plot, args.seed)
        except OSError as error:
            raise cannot_write(args.plot, error) from None
        except ValueError as error:
            raise CliError("cannot write %s: %s" % (args.plot, error)) from None
    if args.json == "-":
        print_json(result)
    elif args.json:
        try:
            with writing(args.json), open(args.json, "w") as f:
                json.dump(result, f, indent=1)
        except OSError as error:
            raise cannot_write(args.json, error) from None
    if args.json != "-":
        for key in ("accuracy_with_differentiator", "accuracy_without_differentiator"):
            r = result[key]
            print("%-34s %.3f +- %.3f" % (key, r["mean"], r["std"]))
        for true, row in result["accuracy_with_differentiator"]["confusion"].items():
            print("  %-8s %s" % (true, " ".join("%s %d" % kv for kv in row.items())))
    return 0
