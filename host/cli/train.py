"""neurohand train --data DIR|SPIKES.npz --model snn|lstm|transformer --task object|object-pose
--out MODEL: train one classifier, with validation, early stopping and a checkpoint at every
best epoch (MODEL is rewritten atomically, so an interrupted run leaves the best so far).
--init MODEL fine-tunes an SNN model file instead of starting from random weights: on a new
session, or without a sensor (--sensors no-skin: the fallback of a live run)."""

from tqdm import tqdm

from ..dataset import DatasetError
from ..layout import LIVE_SOURCES, SENSOR_SETS, source_columns
from ..training import modelfile
from ..training.data import DEFAULT_BIN_MS, TASKS, Source
from ..training.estimator import (
    DEFAULT_BATCH_SIZE,
    DEFAULT_EPOCHS,
    DEFAULT_LEARNING_RATE,
    DEFAULT_PATIENCE,
    SCHEDULES,
    Classifier,
)
from ..training.networks import DEFAULT_SETTINGS, LAVA_DL_SETTINGS, MODEL_KINDS
from . import summary
from .common import CliError, LazyBar, check_bin_ms, check_positive, output_path, print_json


def add_training_arguments(p):
    """The options train and evaluate share."""
    p.add_argument(
        "--data",
        required=True,
        metavar="DIR|SPIKES.npz",
        help="a dataset folder, or a spike-tensor file (neurohand encode)",
    )
    p.add_argument(
        "--epochs",
        type=int,
        default=DEFAULT_EPOCHS,
        help="most epochs per run (%d)" % DEFAULT_EPOCHS,
    )
    p.add_argument(
        "--lr",
        type=float,
        help="Adam's learning rate (%s)"
        % ", ".join("%s %g" % kv for kv in DEFAULT_LEARNING_RATE.items()),
    )
    p.add_argument(
        "--batch-size",
        type=int,
        help="samples per step (%s)" % ", ".join("%s %d" % kv for kv in DEFAULT_BATCH_SIZE.items()),
    )
    p.add_argument(
        "--lava-dl",
        action="store_true",
        help="train the SNN in lava-dl's arithmetic: integer neurons and 8-bit weights (and no "
        "input centring: lava-dl's Dense block has no bias), "
        "bit for bit in the forward, with its surrogate gradient",
    )
    p.add_argument(
        "--early-weight",
        type=float,
        metavar="A",
        help="the SNN's loss counts a spike at the window's start 1 + A times one at its end, "
        "for a model that decides live (the demo's: 4); default %g, lava-dl's SpikeRate"
        % DEFAULT_SETTINGS["snn"]["early_weight"],
    )
    p.add_argument(
        "--weight-scale",
        type=float,
        metavar="S",
        help="the SNN's initial weights times S (default %g; 0.5 gained the iCub "
        "recordings half a point: docs/evaluation/snn-recipe, eighteenth round)"
        % DEFAULT_SETTINGS["snn"]["weight_scale"],
    )
    p.add_argument(
        "--schedule",
        choices=SCHEDULES,
        default="cosine",
        help="the learning rate over the epochs: cosine annealing to 0, or constant",
    )
    p.add_argument(
        "--patience",
        type=int,
        default=DEFAULT_PATIENCE,
        help="stop after this many epochs without a validation accuracy as good as the best",
    )
    p.add_argument(
        "--bin-ms",
        type=float,
        default=None,
        help="the SNN's time step: 40 ms for a dataset folder; a whole multiple of a "
        "spike-tensor file's bins",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--device",
        choices=("cpu", "cuda", "auto"),
        default="auto",
        help="where to train: auto (the default) takes a GPU where torch sees one",
    )
    p.add_argument("--no-progress", action="store_true")


def snn_settings(args):
    """The SNN settings the options ask for (None: the defaults)."""
    settings = dict(LAVA_DL_SETTINGS) if args.lava_dl else {}
    if args.early_weight is not None:
        settings["early_weight"] = args.early_weight
    if args.weight_scale is not None:
        settings["weight_scale"] = args.weight_scale
    if settings and getattr(args, "model", "snn") != "snn":
        given = [
            name
            for name, on in (
                ("--lava-dl", args.lava_dl),
                ("--early-weight", args.early_weight is not None),
                ("--weight-scale", args.weight_scale is not None),
            )
            if on
        ]
        raise CliError(
            "%s %s for the SNN (--model snn)"
            % (" and ".join(given), "is" if len(given) == 1 else "are")
        )
    return settings or None


def check_training_arguments(args):
    if args.epochs < 1 or (args.batch_size or 1) < 1 or args.patience < 1:
        raise CliError("--epochs, --batch-size and --patience must be >= 1")
    if args.lr is not None:
        check_positive("--lr", args.lr)
    if args.early_weight is not None and not args.early_weight >= 0:
        raise CliError("--early-weight must be >= 0")
    if args.weight_scale is not None:
        check_positive("--weight-scale", args.weight_scale)
    if args.bin_ms is not None:
        check_bin_ms(args.bin_ms)
    snn_settings(args)  # the SNN's options given for another model: before any work


def open_source(args, progress, bar=None):
    """The Source of --data; bar: the LazyBar of its encoding (one that vanishes when done)."""
    bar = bar or LazyBar(progress, desc="encoding", unit="trial", leave=False)
    try:
        return Source(args.data, progress=bar.update)
    except DatasetError as error:
        raise CliError(str(error)) from None


def add_sensor_dropout_arguments(p, default=0.0):
    """Sensor dropout (training/estimator.py): what train and demo share."""
    p.add_argument("--sensor-dropout", type=float, default=default, metavar="P",
                   help="silence one source's inputs in a share P of the training samples, so "
                        "that the SNN keeps classifying when a sensor is lost (%g; 0: off)"
                        % default)  # fmt: skip
    p.add_argument("--dropout-sources", metavar="NAMES", default=None,
                   help="the sources --sensor-dropout silences, comma-separated: %s or another "
                        "hand's streams (default: those of %s the inputs have)"
                        % (", ".join(LIVE_SOURCES), ", ".join(LIVE_SOURCES)))  # fmt: skip


def check_sensor_dropout(args):
    """The options on their own, before any work."""
    if not 0 <= args.sensor_dropout < 1:
        raise CliError("--sensor-dropout must be in [0, 1)")
    if args.dropout_sources is not None and not args.sensor_dropout:
        raise CliError("--dropout-sources needs --sensor-dropout P > 0")
    if args.sensor_dropout and getattr(args, "model", "snn") != "snn":
        raise CliError("--sensor-dropout is for the SNN (--model snn)")


def sensor_dropout(args, inputs):
    """(probability, the sources' input columns) of the options, checked against inputs."""
    p = args.sensor_dropout
    if not p:
        return 0.0, ()
    if args.dropout_sources is not None:
        names = [n.strip() for n in args.dropout_sources.split(",") if n.strip()]
    else:
        names = [n for n, groups in LIVE_SOURCES.items() if set(groups) & set(inputs.groups)]
    if not names:
        groups = ", ".join(dict.fromkeys(inputs.groups))
        raise CliError(
            "--sensor-dropout: these inputs have none of %s; name their sources "
            "with --dropout-sources (%s)" % (", ".join(LIVE_SOURCES), groups)
        )
    try:
        return p, tuple(source_columns(inputs.groups, names))
    except ValueError as error:
        raise CliError("--dropout-sources: %s" % error) from None


def init_model(args):
    """The --init model file's fitted SNN, or None; checked before any work."""
    if args.init is None:
        return None
    if args.model != "snn":
        raise CliError("--init fine-tunes an SNN (--model snn)")
    if args.lava_dl or args.early_weight is not None or args.weight_scale is not None:
        raise CliError("--init trains with its model's settings and weights: leave out "
                       "--lava-dl, --early-weight and --weight-scale")  # fmt: skip
    try:
        model, classifier = modelfile.load(args.init)
    except modelfile.ModelFileError as error:
        raise CliError(str(error)) from None
    if model["model"] != "snn":
        raise CliError("--init %s is a %s model, not an SNN" % (args.init, model["model"]))
    return model, classifier


def init_columns(args, init, inputs):
    """For each input channel, its column in the --init model's inputs."""
    model, _ = init
    if list(inputs.classes) != list(model["classes"]):
        raise CliError("the data's %s classes are not the --init model's (%d: %s, ...)"
                       % (args.task, len(model["classes"]), model["classes"][0]))  # fmt: skip
    if inputs.spec.get("bin_ms") != model["inputs"].get("bin_ms"):
        raise CliError("the data is binned at %s ms, the --init model at %s ms (--bin-ms)"
                       % (inputs.spec.get("bin_ms"), model["inputs"].get("bin_ms")))  # fmt: skip
    index = {c: k for k, c in enumerate(model["inputs"]["channels"])}
    missing = [c for c in inputs.channels if c not in index]
    if missing:
        raise CliError("the --init model has no input %s (%d of the data's channels are not "
                       "its inputs)" % (missing[0], len(missing)))  # fmt: skip
    return [index[c] for c in inputs.channels]


def register(subparsers):
    p = subparsers.add_parser("train", help=summary("train"),
                              description=__doc__)  # fmt: skip
    add_training_arguments(p)
    p.add_argument("--model", choices=MODEL_KINDS, default="snn")
    p.add_argument("--task", choices=tuple(TASKS), default="object")
    p.add_argument("--sensors", default="all", metavar="SET",
                   help="the inputs: all (default), one of %s, or one stream of another hand's "
                        "dataset" % ", ".join(s for s in SENSOR_SETS if s != "all"))  # fmt: skip
    p.add_argument(
        "--val-fraction",
        type=float,
        default=0.15,
        help="stratified part of the data held out for early stopping (0.15)",
    )
    add_sensor_dropout_arguments(p)
    p.add_argument("--init", metavar="MODEL",
                   help="fine-tune this SNN model file: start from its weights (of the "
                        "channels the data has, a subset of its inputs) and its settings; "
                        "the data's classes must be its classes")  # fmt: skip
    p.add_argument("--out", required=True, metavar="MODEL", help="the model file to write")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def run(args):
    check_training_arguments(args)
    check_sensor_dropout(args)
    init = init_model(args)
    output_path(args.out)
    if not 0 <= args.val_fraction < 1:
        raise CliError("--val-fraction must be in [0, 1)")
    progress = not args.no_progress
    source = open_source(args, progress)
    bin_ms = args.bin_ms if args.bin_ms is not None or source.tensor is not None \
        else DEFAULT_BIN_MS  # fmt: skip
    if init is not None and args.bin_ms is None:
        bin_ms = init[0]["inputs"]["bin_ms"]
    try:
        inputs = source.inputs(args.model, args.task, args.sensors, bin_ms)
    except DatasetError as error:
        raise CliError(str(error)) from None
    dropout, dropout_columns = sensor_dropout(args, inputs)
    columns = init_columns(args, init, inputs) if init is not None else None
    settings = init[1].settings_ if init is not None else snn_settings(args)

    def save(classifier):
        modelfile.save(args.out, modelfile.to_dict(classifier, inputs.classes, args.task,
                                                   inputs.spec, inputs.channels))  # fmt: skip

    bar = tqdm(total=args.epochs, desc="%s %s" % (args.model, args.task), unit="epoch",
               disable=not progress)  # fmt: skip

    def on_epoch(record):
        bar.update(1)
        bar.set_postfix(loss="%.3f" % record["train_loss"], val="%.3f" % record["val_accuracy"])

    classifier = Classifier(args.model, epochs=args.epochs, learning_rate=args.lr,
                            batch_size=args.batch_size, val_fraction=args.val_fraction,
                            patience=args.patience, seed=args.seed, progress=on_epoch,
                            checkpoint=save, device=args.device, schedule=args.schedule,
                            settings=settings, source_dropout=dropout, sources=dropout_columns,
                            init=init[1] if init else None, init_columns=columns)  # fmt: skip
    try:
        classifier.fit(inputs.X, inputs.y, n_classes=len(inputs.classes))
        save(classifier)  # the best epoch's weights again, now with the calibrated temperature
    except ValueError as error:
        raise CliError(str(error)) from None
    except OSError as error:
        raise CliError(str(error)) from None
    finally:
        bar.close()
    summary = {
        "model": args.model, "task": args.task, "sensors": args.sensors, "out": args.out,
        "samples": len(inputs.y), "classes": len(inputs.classes), "inputs": inputs.X.shape[1:],
        "epochs_run": len(classifier.history_), "best_epoch": classifier.best_epoch_,
        "best_val_accuracy": max(h["val_accuracy"] for h in classifier.history_),
    }  # fmt: skip
    if args.json:
        print_json(summary)
    else:
        for key, value in summary.items():
            print("%-20s %s" % (key, value))
    return 0
