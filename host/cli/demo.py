"""neurohand demo: the whole system on the simulated hand, from nothing, in a few minutes.

1. simulates a training set of grasps: the 14 objects x 3 poses, --train-per-pose each in
   each of --sessions placement sessions (10 x 3: 1260 trials, the paper's dataset size;
   sessions that put the objects down afresh let the model meet new placements, as a user
   records over several sittings),
2. encodes it and trains the spiking classifier on the object task (--epochs, the default
   budget of training), with calibrated confidences and early output spikes weighted in
   its loss (--early-weight), and fine-tunes from it a model without the skin's inputs
   (--fallback-epochs), which takes over live if the skin is lost,
3. plays --trials fresh simulated grasps live, in real time, through the real firmware in
   the MicroPython unix port and the emulated fingertip DAQ and skin, classifying each as
   it unfolds, exactly as `neurohand run --sim` does (--confidence: decide as soon as the
   confidence reaches it, else at the release),
4. prints each trial's prediction, the accuracy, the latency from release to decision, the
   time from contact to a right decision that stays right, and the confidences' calibration
   error, and writes a report (report.md, each trial's decision timeline, a spike raster of
   a live trial, the confusion matrix) to --out. --json ends with one JSON object: trials,
   accuracy, accuracy_at_release, median_decision_latency_ms, median_time_to_stable_s,
   calibration_error, elapsed_s, predictions.
"""

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from ..atomicfile import writing
from ..dataset import DatasetError, open_dataset
from ..layout import source_columns
from ..live.timeline import time_to_stable, timeline
from ..training import modelfile
from ..training.calibration import expected_calibration_error
from ..training.data import Source
from ..training.estimator import DEFAULT_EPOCHS, Classifier
from . import summary
from .common import CliError
from .run import Printer, add_policy_argument, check_policy, decided, run_live, sim_truth
from .train import add_sensor_dropout_arguments, check_sensor_dropout, sensor_dropout

TASK = "object"
BIN_MS = 40.0
# Early output spikes weighted in the loss (snn/loss.py): on grasps of fresh placements its
# decisions were right and stable 0.4 s sooner after contact, and as often right
# (docs/evaluation/snn-recipe, tenth round); Table I keeps the paper's loss.
LIVE_EARLY_WEIGHT = 4.0
# The fallback for a lost skin: the model without the skin's inputs, fine-tuned from the
# main model's weights for these epochs (0.89 on fresh grasps after 4, against 0.92 for a
# model trained 12 epochs without the skin and 0.88 for one trained with sensor dropout,
# which costs the main model's accuracy: docs/evaluation/snn-recipe, twelfth round)
FALLBACK_EPOCHS = 12


def register(subparsers):
    p = subparsers.add_parser("demo", help=summary("demo"), description=__doc__)  # fmt: skip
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
        help="simulated training grasps per object, pose and session (10)",
    )
    p.add_argument("--sessions", type=int, default=3,
                   help="placement sessions of the training set (3: 1260 trials)")  # fmt: skip
    p.add_argument("--epochs", type=int, default=DEFAULT_EPOCHS)
    p.add_argument(
        "--early-weight",
        type=float,
        default=LIVE_EARLY_WEIGHT,
        metavar="A",
        help="the SNN's loss counts a spike at the window's start 1 + A times one at its end, "
        "so that live decisions come early (%g; 0: the paper's loss)" % LIVE_EARLY_WEIGHT,
    )
    add_sensor_dropout_arguments(p)
    p.add_argument("--fallback-epochs", type=int, default=FALLBACK_EPOCHS, metavar="E",
                   help="fine-tune a model without the skin from the main one for E epochs "
                        "(model-no-skin.pt), which classifies if the skin is lost (%d; 0: "
                        "none)" % FALLBACK_EPOCHS)  # fmt: skip
    p.add_argument("--trials", type=int, default=14, help="live grasps (14)")
    p.add_argument("--seed", type=int, default=11)
    add_policy_argument(p)
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    p.set_defaults(func=run)


def _say(args, text):
    print(text, file=sys.stderr if args.json else sys.stdout, flush=True)


def _simulate(args, folder):
    from hil_sim import grasp

    expected = 42 * args.train_per_pose * args.sessions
    if folder.exists():
        try:
            complete = len(open_dataset(folder)) == expected
        except DatasetError:
            complete = False
        if complete:
            _say(args, "training set: %s (already there)" % folder)
            return
        shutil.rmtree(folder)  # the demo's own folder, left incomplete by an interrupted run
    _say(args, "simulating %d training grasps into %s ..." % (expected, folder))
    grasp.simulate(argparse.Namespace(out=str(folder), objects=None, seed=args.seed,
                                      trials_per_pose=args.train_per_pose,
                                      sessions=args.sessions, workers=None,
                                      no_progress=True))  # fmt: skip


def _train(args, folder, model_path):
    _say(args, "encoding and training the SNN (%d epochs) ..." % args.epochs)
    source = Source(folder)
    inputs = source.spikes(TASK, "all", BIN_MS)
    dropout, columns = sensor_dropout(args, inputs)
    classifier = Classifier("snn", epochs=args.epochs, seed=args.seed, patience=args.epochs,
                            settings={"early_weight": args.early_weight},
                            source_dropout=dropout, sources=columns)  # fmt: skip
    classifier.fit(inputs.X, inputs.y, n_classes=len(inputs.classes))
    _save(args, model_path, classifier, inputs, inputs.channels, inputs.spec)
    fallbacks = {}
    if args.fallback_epochs:
        fallbacks["skin"] = _fallback(args, classifier, inputs, model_path.parent)
    return modelfile.load(model_path) + (fallbacks,)


def _fallback(args, main, inputs, out):
    """The no-skin model, fine-tuned from the main one; (model, classifier) of its file."""
    _say(args, "fine-tuning a model without the skin (%d epochs) ..." % args.fallback_epochs)
    skin = set(source_columns(inputs.groups, ["skin"])[0])
    keep = [k for k in range(len(inputs.channels)) if k not in skin]
    classifier = Classifier("snn", epochs=args.fallback_epochs, seed=args.seed,
                            patience=args.fallback_epochs, settings=main.settings_,
                            init=main, init_columns=keep)  # fmt: skip
    classifier.fit(inputs.X[:, keep], inputs.y, n_classes=len(inputs.classes))
    spec = dict(inputs.spec, sensors="no-skin")
    path = out / "model-no-skin.pt"
    _save(args, path, classifier, inputs, [inputs.channels[k] for k in keep], spec)
    return modelfile.load(path)


def _save(args, path, classifier, inputs, channels, spec):
    modelfile.save(path, modelfile.to_dict(classifier, inputs.classes, TASK, spec, channels))
    best = max(h["val_accuracy"] for h in classifier.history_)
    _say(args, "model: %s (validation accuracy %.3f)" % (path, best))


def run(args):
    if args.train_per_pose < 2 or args.epochs < 1 or args.trials < 1 or args.sessions < 1:
        raise CliError("--train-per-pose must be >= 2, --epochs, --sessions and --trials >= 1")
    if not args.early_weight >= 0:
        raise CliError("--early-weight must be >= 0")
    if args.fallback_epochs < 0:
        raise CliError("--fallback-epochs must be >= 0")
    check_policy(args)
    check_sensor_dropout(args)
    from hil_sim.live_hand import SimulatedHand
    from hil_sim.live_run import SimulatedHandLink

    from ..board import micropython_port

    if micropython_port.find_micropython() is None:
        raise CliError("micropython not found: " + micropython_port.INSTALL_HINT)

    started = time.monotonic()
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CliError("cannot create %s: %s" % (out, error.strerror)) from None
    train = out / ("train-%dx%d-seed%d" % (args.train_per_pose, args.sessions, args.seed))
    _simulate(args, train)
    model, classifier, fallbacks = _train(args, train, out / "model.pt")
    hand = SimulatedHand.random(args.trials, args.seed + 1000)
    _say(
        args,
        "playing %d fresh grasps live (%.0f s, real time) ..." % (args.trials, hand.duration_s),
    )
    with SimulatedHandLink(hand, seed=args.seed) as link:
        printer = Printer(False, truth=sim_truth(hand, link, model),
                          out=sys.stderr if args.json else sys.stdout)  # fmt: skip
        runner, trials = run_live(model, classifier, link.ports, hand.duration_s + 2.0, printer,
                                  early_confidence=args.confidence,
                                  fallbacks=fallbacks)  # fmt: skip
    lines = _timelines(runner, model, classifier)
    result = _result(trials, lines, model, len(hand.schedule), time.monotonic() - started)
    _report(out, result, runner, model, lines, args.confidence)
    if args.json:
        print(json.dumps(result))
    else:
        print(_summary_line(result))
        print("report: %s" % (out / "report.md"))
    return 0


def _timelines(runner, model, classifier):
    """Each finished trial's decision Timeline (live/timeline.py), None where it had no bins."""
    return [None if x is None or not x.shape[1] else
            timeline(classifier, x, t["window_start_s"], model["inputs"]["bin_ms"])
            for t, x in zip(runner.trials, runner.trial_inputs)]  # fmt: skip


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _result(trials, lines, model, played, elapsed_s):
    classes = model["classes"]
    predictions = []
    for t, line in zip(trials, lines):
        true = t.get("true")
        stable = None
        if line is not None and true in classes:
            stable = time_to_stable(line, classes.index(true), t["contact_s"])
        predictions.append({
            "true": true, "predicted": decided(t), "at_release": t["decision"],
            "confidence": t["early"]["confidence"] if "early" in t else t["confidence"],
            "release_confidence": t["confidence"], "latency_ms": t["decision_latency_ms"],
            "decided_after_contact_s": (t["early"]["t"] - t["contact_s"]) if "early" in t
            else None,
            "time_to_stable_s": stable,
        })  # fmt: skip
    judged = [p for p in predictions if p["true"] is not None]
    latencies = [t["decision_latency_ms"] for t in trials if not t.get("stopped")]

    def accuracy(key):
        return float(np.mean([p["true"] == p[key] for p in judged])) if judged else 0.0

    return {
        "trials": len(trials),
        "grasps_played": played,
        "accuracy": accuracy("predicted"),
        "accuracy_at_release": accuracy("at_release"),
        "median_decision_latency_ms": _median(latencies),
        "median_time_to_stable_s": _median([p["time_to_stable_s"] for p in judged]),
        "calibration_error": expected_calibration_error(
            [p["confidence"] for p in judged], [p["true"] == p["predicted"] for p in judged]
        ),
        "elapsed_s": elapsed_s,
        "predictions": predictions,
    }


def _summary_line(result):
    latency, stable = result["median_decision_latency_ms"], result["median_time_to_stable_s"]
    return ("accuracy %.3f over %d trials (%d grasps played), median latency from release %s "
            "ms, median time from contact to a stable right decision %s s, calibration error "
            "%.3f, %.0f s in all"
            % (result["accuracy"], result["trials"], result["grasps_played"],
               "-" if latency is None else "%.0f" % latency,
               "-" if stable is None else "%.2f" % stable, result["calibration_error"],
               result["elapsed_s"]))  # fmt: skip


def _plot_timelines(path, trials, lines, result, classes):
    """One panel per trial: the decision's confidence against time from contact, green where
    it is the true class, red where not; the window's start, the release and the final
    decision marked."""
    import matplotlib.pyplot as plt

    n = len(lines)
    cols = min(n, 7)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 1.8 * rows), squeeze=False,
                             sharey=True)  # fmt: skip
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for k, (t, line, p) in enumerate(zip(trials, lines, result["predictions"])):
        ax = axes.ravel()[k]
        if line is not None:
            x = line.t_s - t["contact_s"]
            right = np.array([classes[d] == p["true"] for d in line.decision])
            ax.scatter(x, line.confidence, s=3, c=np.where(right, "tab:green", "tab:red"))
        ax.axvline(t["window_start_s"] - t["contact_s"], color="0.6", lw=0.8, ls=":")
        ax.axvline(0.0, color="0.3", lw=0.8)
        ax.axvline(t["release_s"] - t["contact_s"], color="tab:blue", lw=0.8, ls="--")
        ax.axvline(t["t"] - t["contact_s"], color="k", lw=0.8, ls="-.")
        ax.set_ylim(0, 1)
        ax.set_title("%d: %s%s" % (k + 1, p["true"], "" if p["predicted"] == p["true"]
                                   else " (%s)" % p["predicted"]), fontsize=7)  # fmt: skip
        ax.tick_params(labelsize=6)
    fig.supxlabel("s from contact (dotted: window start, solid: contact, dashed: release, "
                  "dash-dot: final decision)", fontsize=7)  # fmt: skip
    fig.supylabel("confidence (green: the true class)", fontsize=7)
    fig.tight_layout()
    with writing(path):
        fig.savefig(path, dpi=110)
    plt.close(fig)


def _report(out, result, runner, model, lines, policy):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = []
    if lines:
        _plot_timelines(out / "timeline.png", runner.trials, lines, result, model["classes"])
        figures.append("timeline.png")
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
        with writing(out / "raster.png"):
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
    with writing(out / "confusion.png"):
        fig.savefig(out / "confusion.png", dpi=110)
    plt.close(fig)
    figures.append("confusion.png")
    policy_text = (
        "at the release"
        if policy is None
        else "as soon as the confidence reaches %.2f, else at the release" % policy
    )
    text = ["# neurohand demo", "", _summary_line(result) + ".", "",
            "Decision policy: %s. Accuracy of the decisions at the release: %.3f. The "
            "confidences are calibrated on the validation part (temperature scaling); the "
            "calibration error is the expected calibration error of the decisions' "
            "confidences." % (policy_text, result["accuracy_at_release"]), "",
            "| trial | true | predicted | confidence | latency (ms) | stable after contact (s) |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    for k, p in enumerate(result["predictions"]):
        stable = p["time_to_stable_s"]
        text.append("| %d | %s | %s | %.2f | %.0f | %s |"
                    % (k + 1, p["true"], p["predicted"], p["confidence"], p["latency_ms"],
                       "-" if stable is None else "%.2f" % stable))  # fmt: skip
    text += [""] + ["![%s](%s)" % (f, f) for f in figures]
    with writing(out / "report.md"):
        (out / "report.md").write_text("\n".join(text) + "\n")
