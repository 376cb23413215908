"""neurohand demo: the whole system on the simulated hand, from nothing, in a few minutes.

1. simulates a training set of grasps (the 14 objects x 3 poses, --train-per-pose each),
2. encodes it and trains the spiking classifier on the object task (--epochs),
3. plays --trials fresh simulated grasps live, in real time, through the real firmware in
   the MicroPython unix port and the emulated fingertip DAQ and skin, classifying each as
   it unfolds, exactly as `neurohand run --sim` does,
4. prints each trial's prediction, the accuracy and the latency from release to decision,
   and writes a report (report.md, a spike raster of a live trial, the confusion matrix)
   to --out. --json ends with one JSON object: trials, accuracy,
   median_decision_latency_ms, elapsed_s.
"""

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from ..dataset import DatasetError, open_dataset
from ..training import modelfile
from ..training.data import Source
from ..training.estimator import Classifier
from .common import CliError
from .run import Printer, run_live, sim_truth

TASK = "object"
BIN_MS = 40.0


def register(subparsers):
    p = subparsers.add_parser("demo", help="the simulated hand end to end: simulate, train, "
                              "classify live", description=__doc__)  # fmt: skip
    p.add_argument(
        "--out",
        default="neurohand-demo",
        metavar="DIR",
        help="where the dataset, model and report go (neurohand-demo/)",
    )
    p.add_argument(
        "--train-per-pose",
        type=int,
        default=10,
        help="simulated training grasps per object and pose (10: 420 trials)",
    )
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--trials", type=int, default=14, help="live grasps (14)")
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    p.set_defaults(func=run)


def _say(args, text):
    print(text, file=sys.stderr if args.json else sys.stdout, flush=True)


def _simulate(args, folder):
    from hil_sim import grasp

    expected = 42 * args.train_per_pose
    if folder.exists():
        try:
            complete = len(open_dataset(folder)) == expected
        except DatasetError:
            complete = False
        if complete:
            _say(args, "training set: %s (already there)" % folder)
            return
        shutil.rmtree(folder)  # the demo's own folder, left incomplete by an interrupted run
    _say(args, "simulating %d training grasps into %s ..." % (42 * args.train_per_pose, folder))
    grasp.simulate(argparse.Namespace(out=str(folder), objects=None, seed=args.seed,
                                      trials_per_pose=args.train_per_pose, workers=None,
                                      no_progress=True))  # fmt: skip


def _train(args, folder, model_path):
    _say(args, "encoding and training the SNN (%d epochs) ..." % args.epochs)
    source = Source(folder)
    inputs = source.spikes(TASK, "all", BIN_MS)
    classifier = Classifier("snn", epochs=args.epochs, seed=args.seed, patience=args.epochs)
    classifier.fit(inputs.X, inputs.y, n_classes=len(inputs.classes))
    model = modelfile.to_dict(classifier, inputs.classes, TASK, inputs.spec, inputs.channels)
    modelfile.save(model_path, model)
    best = max(h["val_accuracy"] for h in classifier.history_)
    _say(args, "model: %s (validation accuracy %.3f)" % (model_path, best))
    return modelfile.load(model_path)


def run(args):
    if args.train_per_pose < 2 or args.epochs < 1 or args.trials < 1:
        raise CliError("--train-per-pose must be >= 2, --epochs and --trials >= 1")
    from hil_sim.live_hand import SimulatedHand
    from hil_sim.live_run import SimulatedHandLink

    from .. import micropython_port

    if micropython_port.find_micropython() is None:
        raise CliError("micropython not found: " + micropython_port.INSTALL_HINT)

    started = time.monotonic()
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CliError("cannot create %s: %s" % (out, error.strerror)) from None
    train = out / ("train-%d-seed%d" % (args.train_per_pose, args.seed))
    _simulate(args, train)
    model, classifier = _train(args, train, out / "model.pt")
    hand = SimulatedHand.random(args.trials, args.seed + 1000)
    _say(
        args,
        "playing %d fresh grasps live (%.0f s, real time) ..." % (args.trials, hand.duration_s),
    )
    with SimulatedHandLink(hand, seed=args.seed) as link:
        printer = Printer(False, truth=sim_truth(hand, link, model),
                          out=sys.stderr if args.json else sys.stdout)  # fmt: skip
        runner, trials = run_live(model, classifier, link.ports, hand.duration_s + 2.0, printer)
    result = _result(trials, len(hand.schedule), time.monotonic() - started)
    _report(out, result, runner, model)
    if args.json:
        print(json.dumps(result))
    else:
        latency = result["median_decision_latency_ms"]
        print("accuracy %.3f over %d trials (%d grasps played), median latency %s ms, %.0f s"
              % (result["accuracy"], result["trials"], result["grasps_played"],
                 "-" if latency is None else "%.0f" % latency, result["elapsed_s"]))  # fmt: skip
        print("report: %s" % (out / "report.md"))
    return 0


def _result(trials, played, elapsed_s):
    judged = [t for t in trials if t.get("true") is not None]
    latencies = [t["decision_latency_ms"] for t in trials if not t.get("stopped")]
    return {
        "trials": len(trials),
        "grasps_played": played,
        "accuracy": float(np.mean([t["true"] == t["decision"] for t in judged])) if judged
        else 0.0,
        "median_decision_latency_ms": float(np.median(latencies)) if latencies else None,
        "elapsed_s": elapsed_s,
        "predictions": [{"true": t.get("true"), "predicted": t["decision"],
                         "confidence": t["confidence"],
                         "latency_ms": t["decision_latency_ms"]} for t in trials],
    }  # fmt: skip


def _report(out, result, runner, model):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = []
    inputs = [x for x in runner.trial_inputs if x is not None]
    if inputs:
        x = inputs[-1]
        fig, ax = plt.subplots(figsize=(9, 4))
        rows, cols = np.nonzero(x)
        ax.scatter(cols * model["inputs"]["bin_ms"] / 1000, rows, s=2, c="k", marker="|")
        ax.set_xlabel("time in the trial's window (s)")
        ax.set_ylabel("input channel")
        ax.set_title("live trial %d: the SNN's input spikes (%g ms bins)"
                     % (len(inputs), model["inputs"]["bin_ms"]))  # fmt: skip
        fig.tight_layout()
        fig.savefig(out / "raster.png", dpi=110)
        plt.close(fig)
        figures.append("raster.png")
    classes = model["classes"]
    matrix = np.zeros((len(classes), len(classes)), dtype=int)
    for p in result["predictions"]:
        if p["true"] in classes:
            matrix[classes.index(p["true"]), classes.index(p["predicted"])] += 1
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.imshow(matrix, cmap="Blues")
    ax.set_xticks(range(len(classes)), classes, rotation=90, fontsize=7)
    ax.set_yticks(range(len(classes)), classes, fontsize=7)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    fig.tight_layout()
    fig.savefig(out / "confusion.png", dpi=110)
    plt.close(fig)
    figures.append("confusion.png")
    latency = result["median_decision_latency_ms"]
    summary = (
        "Accuracy %.3f over %d live trials (%d grasps played); median latency from release "
        "to final decision %s ms; %.0f s in all."
        % (result["accuracy"], result["trials"], result["grasps_played"],
           "-" if latency is None else "%.0f" % latency, result["elapsed_s"])
    )  # fmt: skip
    lines = ["# neurohand demo", "", summary, "",
             "| trial | true | predicted | confidence | latency (ms) |",
             "|---|---|---|---|---|"]  # fmt: skip
    for k, p in enumerate(result["predictions"]):
        lines.append(
            "| %d | %s | %s | %.2f | %.0f |"
            % (k + 1, p["true"], p["predicted"], p["confidence"], p["latency_ms"])
        )
    lines += [""] + ["![%s](%s)" % (f, f) for f in figures]
    (out / "report.md").write_text("\n".join(lines) + "\n")
