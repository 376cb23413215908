"""The evaluation's report: a Markdown file with Table I and Table II next to the paper's
figures, the settings and wall times, and PNG figures beside it (confusion matrices summed
over the repeats, training curves of every run)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..atomicfile import writing

MODEL_NAMES = {"snn": "Neuromorphic classifier (SNN)", "transformer": "Transformer",
               "lstm": "LSTM"}  # fmt: skip
SENSOR_NAMES = {
    "all": "All sensors combined", "fingertip": "Fingertip force sensors only",
    "skin-force": "Robot skin force only", "proprio": "Proprioception only",
    "skin-accel": "Robot skin acceleration only",
}  # fmt: skip


def _pct(entry):
    return "%.2f%% (%.3f)" % (100 * entry["mean"], entry["std"])


def _runs_of(results, model, task, sensors):
    return [r for r in results["runs"]
            if (r["model"], r["task"], r["sensors"]) == (model, task, sensors)]  # fmt: skip


def plot_confusion(runs, path, title):
    matrix = np.sum([np.asarray(r["confusion"]) for r in runs], axis=0)
    classes = runs[0]["classes"]
    fig, ax = plt.subplots(figsize=(0.28 * len(classes) + 3, 0.28 * len(classes) + 2.5))
    ax.imshow(matrix, cmap="Blues")
    ax.set_xticks(range(len(classes)), classes, rotation=90, fontsize=6)
    ax.set_yticks(range(len(classes)), classes, fontsize=6)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    with writing(path):
        fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curves(results, path):
    keys = sorted({(r["model"], r["task"], r["sensors"]) for r in results["runs"]})
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, key in enumerate(keys):
        for i, run in enumerate(_runs_of(results, *key)):
            epochs = [h["epoch"] for h in run["history"]]
            label = "%s / %s / %s" % key if i == 0 else None
            style = dict(color=colours[k % len(colours)], lw=0.8, alpha=0.8)
            axes[0].plot(epochs, [h["train_accuracy"] for h in run["history"]], **style,
                         label=label)  # fmt: skip
            axes[1].plot(epochs, [h["val_accuracy"] for h in run["history"]], **style)
    axes[0].set_title("training accuracy")
    axes[1].set_title("validation accuracy")
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    with writing(path):
        fig.savefig(path, dpi=110)
    plt.close(fig)


def _reused(results):
    n = results.get("reused_runs", 0)
    if not n:
        return ""
    return " (%d of the %d runs were finished by an earlier, interrupted invocation)" % (
        n,
        len(results["runs"]),
    )


def _where(settings):
    threads = settings.get("threads_per_run")
    each = "%d torch threads per run" % threads if threads else "torch's default threads"
    engine = settings.get("engine", "serial")
    if engine == "processes":
        return "%d worker processes, %s" % (settings["workers"], each)
    if engine == "ray":
        return "Ray tasks (%s), %s" % (settings["address"], each)
    return "one run at a time, %s" % each


def write_report(results, path, data_description=""):
    """Write the Markdown report to `path` and its figures next to it; returns the paths of
    the figures."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stem = path.with_suffix("")
    figures = []
    s = results["settings"]
    lines = ["# neurohand evaluation", ""]
    if data_description:
        lines += [data_description, ""]
    lines += [
        "Protocol: stratified %d/%d train/test split, %d repeats (seeds %d..%d), mean and "
        "standard deviation (population, as a fraction) of the test accuracy; every model of a "
        "repeat sees the same split. Training: up to %d epochs, early stopping on a stratified "
        "15 %% validation part of the training split (patience %s; an epoch as good as the best "
        "counts as an improvement), the best validation epoch's weights tested (the later of "
        "equally good ones)."
        % (round(100 * s["train_fraction"]), round(100 * (1 - s["train_fraction"])),
           s["repeats"], s["seed"], s["seed"] + s["repeats"] - 1, s["epochs"],
           s.get("patience")),
        "",
        "Total wall time: %.1f min%s; %s." % (results["wall_time_s"] / 60,
                                              _reused(results), _where(s)),
        "",
    ]  # fmt: skip
    if results["table1"]:
        n = {task: next((len(r["classes"]) for r in results["runs"] if r["task"] == task), 0)
             for task in ("object", "object-pose")}  # fmt: skip
        lines += ["## Table I: accuracy, all sensors", "",
                  "| model | object (%d classes) | paper | object-pose (%d classes) | paper "
                  "| s per run |" % (n["object"], n["object-pose"]),
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for model, tasks in results["table1"].items():
            cells = []
            for task in ("object", "object-pose"):
                e = tasks.get(task)
                cells += [_pct(e), _pct(e["paper"])] if e else ["-", "-"]
            times = "/".join("%.0f" % tasks[t]["seconds"]["mean"] for t in tasks)
            lines.append("| %s | %s | %s |" % (MODEL_NAMES[model], " | ".join(cells), times))
        lines.append("")
    if results["table2"]:
        lines += ["## Table II: ablation, SNN, object-pose task", "",
                  "| sensory signals | accuracy | paper | s per run |",
                  "|---|---|---|---|"]  # fmt: skip
        for sensors, e in results["table2"].items():
            lines.append(
                "| %s | %s | %s | %.0f |"
                % (SENSOR_NAMES[sensors], _pct(e), _pct(e["paper"]), e["seconds"]["mean"])
            )
        lines.append("")
    lines += ["## Figures", ""]
    keys = sorted({(r["model"], r["task"]) for r in results["runs"] if r["sensors"] == "all"})
    for model, task in keys:
        figure = Path("%s-confusion-%s-%s.png" % (stem, model, task))
        plot_confusion(_runs_of(results, model, task, "all"), figure,
                       "%s, %s (summed over repeats)" % (MODEL_NAMES[model], task))  # fmt: skip
        figures.append(figure)
        lines.append("![%s %s](%s)" % (model, task, figure.name))
    curves = Path("%s-training-curves.png" % stem)
    plot_curves(results, curves)
    figures.append(curves)
    lines += ["", "![training curves](%s)" % curves.name, "", "## Runs", "",
              "| model | task | sensors | repeat | accuracy | epochs (best) | s |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in results["runs"]:
        lines.append("| %s | %s | %s | %d | %.4f | %d (%d) | %.1f |" % (
            r["model"], r["task"], r["sensors"], r["repeat"], r["accuracy"], r["epochs_run"],
            r["best_epoch"], r["seconds"]))  # fmt: skip
    with writing(path):
        path.write_text("\n".join(lines) + "\n")
    return figures
