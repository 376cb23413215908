"""neurohand test --model MODEL --data DATA: score a trained model on another dataset folder or
spike-tensor file (a new recording session, another day, a held-out set): accuracy, recall
per class and the confusion matrix. The data must give the model's input channels; its labels
must be classes the model knows (it may have fewer). --report writes a Markdown report with
the confusion matrix as a figure beside it."""

from pathlib import Path

from ..atomicfile import writing
from ..dataset import DatasetError
from ..training import modelfile
from ..training.data import Source
from ..training.report import plot_confusion
from ..training.scoring import ScoringError, score
from . import summary
from .common import CliError, output_path, print_json


def register(subparsers):
    p = subparsers.add_parser("test", help=summary("test"),
                              description=__doc__)  # fmt: skip
    p.add_argument("--model", required=True, metavar="MODEL", help="a model file")
    p.add_argument("--data", required=True, metavar="DATA",
                   help="a dataset folder or a spike-tensor file (.npz)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--report", metavar="REPORT.md", help="write a Markdown report")
    p.add_argument("--workers", type=int, default=None, help="encoding processes")
    p.set_defaults(func=run)


def run(args):
    if args.report:
        output_path(args.report, create_folder=True)
    try:
        model, classifier = modelfile.load(args.model)
    except modelfile.ModelFileError as error:
        raise CliError(str(error)) from None
    try:
        # another hand's streams are encoded with the calibration the model was trained with
        source = Source(args.data, encode_workers=args.workers,
                        calibration=model["inputs"].get("encoding"))  # fmt: skip
        result = score(model, classifier, source)
    except (DatasetError, ScoringError) as error:
        raise CliError("%s on %s: %s" % (args.model, args.data, error)) from None
    result["model_file"], result["data"] = str(args.model), str(args.data)
    if args.report:
        _write_report(result, Path(args.report))
    if args.json:
        print_json(result)
    else:
        _print(result)
    return 0


def _print(result):
    print("%s (%s, %s, %d classes) on %s: %d samples"
          % (result["model_file"], result["model"], result["task"], len(result["classes"]),
             result["data"], result["samples"]))  # fmt: skip
    print("accuracy %.4f, calibration error %.3f" % (result["accuracy"],
                                                     result["calibration_error"]))  # fmt: skip
    for name, recall in result["recall"].items():
        print("  %-28s recall %.3f" % (name, recall))


def _write_report(result, path):
    figure = path.with_suffix("").with_name(path.stem + "-confusion.png")
    plot_confusion([result], figure, "%s, %s on %s" % (result["model"], result["task"],
                                                       result["data"]))  # fmt: skip
    lines = [
        "# neurohand test", "",
        "Model `%s` (%s, task %s, %d classes) on `%s`: %d samples." % (
            result["model_file"], result["model"], result["task"], len(result["classes"]),
            result["data"], result["samples"]),
        "", "Accuracy: **%.4f**" % result["accuracy"], "",
        "Expected calibration error of the confidences: %.3f" % result["calibration_error"], "",
        "| class | recall |", "|---|---|",
    ]  # fmt: skip
    lines += ["| %s | %.3f |" % item for item in result["recall"].items()]
    lines += ["", "![confusion](%s)" % figure.name, ""]
    with writing(path):
        path.write_text("\n".join(lines))
