"""neurohand evaluate --data DIR|SPIKES.npz: the paper's protocol, stratified 70/30 splits
repeated (5 by default), for Table I (models x tasks) and, with --ablation, Table II (the SNN
on the object-pose task with one modality at a time); writes the results as JSON and a
Markdown report with confusion matrices and training curves."""

import json
import sys

from tqdm import tqdm

from ..dataset import DatasetError
from ..training.data import TASKS
from ..training.evaluate import evaluate
from ..training.networks import MODEL_KINDS
from ..training.report import write_report
from .common import CliError, LazyBar, output_path
from .train import (
    DEFAULT_BIN_MS,
    add_training_arguments,
    check_training_arguments,
    open_source,
    snn_settings,
)  # fmt: skip


def _list(choices):
    def parse(text):
        items = [x.strip() for x in text.split(",") if x.strip()]
        bad = [x for x in items if x not in choices]
        if bad or not items:
            raise ValueError(text)
        return items

    parse.__name__ = "one or more of " + ",".join(choices)
    return parse


def register(subparsers):
    p = subparsers.add_parser("evaluate", help="the paper's Tables I and II, repeated splits",
                              description=__doc__)  # fmt: skip
    add_training_arguments(p)
    p.add_argument(
        "--models",
        type=_list(MODEL_KINDS),
        default=list(MODEL_KINDS),
        help="comma-separated: snn,lstm,transformer (all)",
    )
    p.add_argument(
        "--tasks",
        type=_list(tuple(TASKS)),
        default=list(TASKS),
        help="comma-separated: object,object-pose (both)",
    )
    p.add_argument("--ablation", action="store_true", help="also Table II")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--split", type=float, default=0.7, help="training fraction (0.7)")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON (- for stdout)")
    p.add_argument("--report", metavar="OUT.md", help="write the Markdown report and figures")
    p.set_defaults(func=run)


def run(args):
    check_training_arguments(args)
    if args.repeats < 1 or not 0 < args.split < 1:
        raise CliError("--repeats must be >= 1 and --split in (0, 1)")
    for path in (args.json, args.report):
        if path and path != "-":
            output_path(path, create_folder=True)  # now, not after an hour of training
    progress = not args.no_progress
    source = open_source(args, progress)
    bin_ms = args.bin_ms if args.bin_ms is not None or source.tensor is not None \
        else DEFAULT_BIN_MS  # fmt: skip
    options = {"epochs": args.epochs, "learning_rate": args.lr, "batch_size": args.batch_size,
               "patience": args.patience, "bin_ms": bin_ms, "device": args.device,
               "schedule": args.schedule, "snn_settings": snn_settings(args)}  # fmt: skip
    bar = LazyBar(progress, desc="runs", unit="run")

    def on_run(done, total, result):
        bar.kw["total"] = total
        bar.update(1)
        tqdm.write("%s %s %s repeat %d: accuracy %.4f (%d epochs, %.0f s)" % (
            result["model"], result["task"], result["sensors"], result["repeat"],
            result["accuracy"], result["epochs_run"], result["seconds"]),
            file=sys.stderr)  # fmt: skip

    try:
        results = evaluate(source, args.models, args.tasks, args.ablation, args.repeats,
                           args.split, args.seed, options, on_run)  # fmt: skip
    except (DatasetError, ValueError) as error:
        raise CliError(str(error)) from None
    finally:
        bar.close()
    results["data"] = str(args.data)
    text = json.dumps(results, indent=1)
    try:
        if args.json == "-":
            print(text)
        elif args.json:
            with open(args.json, "w") as f:
                f.write(text + "\n")
        if args.report:
            write_report(results, args.report, "Data: `%s`." % args.data)
    except OSError as error:
        raise CliError("cannot write: %s" % error) from None
    if args.json != "-":
        _print_tables(results)
    return 0


def _print_tables(results):
    for model, tasks in results["table1"].items():
        for task, e in tasks.items():
            print(
                "%-12s %-12s %.4f +- %.4f   (paper %.4f +- %.3f)"
                % (model, task, e["mean"], e["std"], e["paper"]["mean"], e["paper"]["std"])
            )
    for sensors, e in results["table2"].items():
        print(
            "ablation %-12s %.4f +- %.4f   (paper %.4f +- %.3f)"
            % (sensors, e["mean"], e["std"], e["paper"]["mean"], e["paper"]["std"])
        )
    print("wall time %.1f min" % (results["wall_time_s"] / 60))
