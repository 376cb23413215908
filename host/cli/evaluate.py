"""neurohand evaluate --data DIR|SPIKES.npz: the paper's protocol, stratified 70/30 splits
repeated (5 by default), for Table I (models x tasks) and, with --ablation, Table II (the SNN
on the object-pose task with one modality at a time); writes the results as JSON and a
Markdown report with confusion matrices and training curves.

With --out FOLDER every run is saved there as it finishes; the same command run again after
an interruption trains only the runs that are missing. --workers N trains N runs at a time
on this machine, --ray ADDRESS on a Ray cluster."""

import json
import sys

from tqdm import tqdm

from .. import __version__
from ..atomicfile import writing
from ..dataset import DatasetError
from ..training import engines
from ..training.data import DEFAULT_BIN_MS, TASKS
from ..training.evaluate import evaluate
from ..training.networks import MODEL_KINDS
from ..training.report import write_report
from ..training.runstore import RunStore, StoreError, code_hash, data_hash
from . import summary
from .common import CliError, LazyBar, cannot_write, output_path
from .train import (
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
    p = subparsers.add_parser("evaluate", help=summary("evaluate"),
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
        default=None,
        help="comma-separated: object,object-pose (default: both, or the one the data has "
        "labels for)",
    )
    p.add_argument("--ablation", action="store_true", help="also Table II")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--split", type=float, default=0.7, help="training fraction (0.7)")
    p.add_argument("--json", metavar="OUT", help="write the results as JSON (- for stdout)")
    p.add_argument("--report", metavar="OUT.md", help="write the Markdown report and figures")
    p.add_argument(
        "--out",
        metavar="FOLDER",
        help="keep every finished run in FOLDER as it ends, and resume from it: the same "
        "command run again trains only the runs still missing (FOLDER/results.json: the tables)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=1,
        help="runs trained at a time in worker processes on this machine (1)",
    )
    where.add_argument("--ray", metavar="auto|local|ADDRESS",
                       help="train the runs as Ray tasks: auto (the cluster this machine is "
                       "in), local (a Ray instance started here), or a cluster's address; "
                       "needs pip install 'neurohand[cluster]'")  # fmt: skip
    p.add_argument("--threads", type=int,
                   help="torch threads per run (default: this machine's CPUs shared out among "
                   "the workers; 1 per Ray task)")  # fmt: skip
    p.set_defaults(func=run)


def _engine(args):
    if args.workers < 1 or (args.threads is not None and args.threads < 1):
        raise CliError("--workers and --threads must be >= 1")
    if args.ray:
        try:
            return engines.Ray(args.ray, args.threads)
        except engines.RunError as error:
            raise CliError(str(error)) from None
    if args.workers > 1:
        return engines.Processes(args.workers, args.threads)
    return engines.Serial(args.threads)


def _store(args, options):
    """The resumable output folder (None without --out)."""
    if not args.out:
        return None
    try:
        digest = data_hash(args.data)
    except OSError as error:
        raise CliError("cannot read %s: %s" % (args.data, error)) from None
    configuration = {k: v for k, v in options.items() if k != "device"}
    configuration.update(data_sha256=digest, train_fraction=args.split, seed=args.seed,
                         neurohand=__version__, code_sha256=code_hash())  # fmt: skip
    try:
        return RunStore(args.out, configuration).open()
    except StoreError as error:
        raise CliError(str(error)) from None


def _labelled_tasks(source, path):
    """The paper's tasks that the data has labels for (a recording may name objects only)."""
    tasks = []
    for task in TASKS:
        try:
            source.labels(task)
        except DatasetError:
            continue
        tasks.append(task)
    if not tasks:
        raise CliError("%s has no labels of any task (%s)" % (path, ", ".join(TASKS)))
    return tasks


def run(args):
    check_training_arguments(args)
    if args.repeats < 1 or not 0 < args.split < 1:
        raise CliError("--repeats must be >= 1 and --split in (0, 1)")
    engine = _engine(args)
    for path in (args.json, args.report):
        if path and path != "-":
            output_path(path, create_folder=True)  # now, not after an hour of training
    progress = not args.no_progress
    encoding = LazyBar(progress, desc="encoding", unit="trial", leave=False)
    source = open_source(args, progress, encoding)
    bin_ms = args.bin_ms if args.bin_ms is not None or source.tensor is not None \
        else DEFAULT_BIN_MS  # fmt: skip
    options = {"epochs": args.epochs, "learning_rate": args.lr, "batch_size": args.batch_size,
               "patience": args.patience, "bin_ms": bin_ms, "device": args.device,
               "schedule": args.schedule, "snn_settings": snn_settings(args)}  # fmt: skip
    store = _store(args, options)
    bar = LazyBar(progress, desc="runs", unit="run")

    def on_start(job, counts):
        encoding.close()  # the inputs are ready once a run starts
        bar.kw.update(total=counts["total"], initial=counts["reused"])  # (on creation)
        bar.update(0)
        if bar.bar is not None:
            waiting = counts["running"] or counts["submitted"]
            bar.bar.set_postfix_str("%d %s" % (waiting, "training" if counts["running"]
                                              else "submitted"))  # fmt: skip

    def on_run(result, counts):
        on_start(None, counts)
        bar.update(1)
        tqdm.write("%s %s %s repeat %d: accuracy %.4f (%d epochs, %.0f s)" % (
            result["model"], result["task"], result["sensors"], result["repeat"],
            result["accuracy"], result["epochs_run"], result["seconds"]),
            file=sys.stderr)  # fmt: skip

    tasks = args.tasks if args.tasks is not None else _labelled_tasks(source, args.data)
    try:
        results = evaluate(source, args.models, tasks, args.ablation, args.repeats,
                           args.split, args.seed, options, engine, store, on_run,
                           on_start)  # fmt: skip
    except (DatasetError, ValueError, engines.RunError, StoreError) as error:
        raise CliError(str(error) + _kept(store)) from None
    except KeyboardInterrupt:
        if store is not None:
            print(_kept(store).strip(), file=sys.stderr)
        raise
    finally:
        bar.close()
    results["data"] = str(args.data)
    text = json.dumps(results, indent=1)
    try:
        if store is not None:
            store.save_results(results)
        if args.json == "-":
            print(text)
        elif args.json:
            with writing(args.json), open(args.json, "w") as f:
                f.write(text + "\n")
        if args.report:
            with writing(args.report):
                write_report(results, args.report, "Data: `%s`." % args.data)
    except OSError as error:
        raise cannot_write(args.out or args.json or args.report, error) from None
    if args.json != "-":
        _print_tables(results)
    return 0


def _kept(store):
    """Where the finished runs are, for a message about an evaluation that stopped."""
    if store is None:
        return ""
    n = len(list(store.runs_folder.glob("*.json")))
    return ("\n%d finished runs are kept in %s; the same command continues from them"
            % (n, store.folder))  # fmt: skip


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
