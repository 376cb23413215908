"""The paper's evaluation protocol: stratified 70/30 splits, repeated, mean and standard
deviation of the test accuracy, for Table I (models x tasks, all sensors) and Table II (the
SNN on the object-pose task with one sensor modality at a time).

Repeat r draws one stratified split per task (seed + r) that every model of that repeat
shares, so the models are compared on the same test trials. Each run trains from scratch
(estimator.Classifier, seed + r) with early stopping on a validation part of its training
split, and is tested once on the test split. std is the population standard deviation over
the repeats (numpy's default), as a fraction like the paper's.

Runs are independent: where they train (engines.py) and whether an earlier, interrupted
evaluation already finished some (runstore.py) does not change any result.
"""

import time

import numpy as np
from sklearn.model_selection import train_test_split

from .engines import Serial
from .runs import Job

# The paper's figures (Tables "Accuracy" and "Ablation Test Results"): (mean, std) fractions.
PAPER_TABLE1 = {
    "snn": {"object": (0.9950, 0.002), "object-pose": (0.9714, 0.009)},
    "transformer": {"object": (0.9479, 0.012), "object-pose": (0.9218, 0.019)},
    "lstm": {"object": (0.9278, 0.015), "object-pose": (0.8672, 0.090)},
}
PAPER_TABLE2 = {
    "all": (0.9714, 0.009),
    "fingertip": (0.8947, 0.008),
    "skin-force": (0.8221, 0.008),
    "proprio": (0.5830, 0.019),
    "skin-accel": (0.4642, 0.019),
}
ABLATION_MODEL, ABLATION_TASK = "snn", "object-pose"


def plan(models, tasks, ablation):
    """The (model, task, sensors) runs of one repeat: Table I, then Table II's others."""
    runs = [(m, t, "all") for m in models for t in tasks]
    if ablation:
        runs += [(ABLATION_MODEL, ABLATION_TASK, s) for s in PAPER_TABLE2
                 if (ABLATION_MODEL, ABLATION_TASK, s) not in runs]  # fmt: skip
    return runs


def split(y, train_fraction, seed):
    """Indices (train, test) of a stratified split."""
    index = np.arange(len(y))
    present = np.bincount(y)
    present = present[present > 0]
    n_test = len(y) - int(np.floor(train_fraction * len(y)))
    if present.min() < 2 or n_test < len(present) or len(y) - n_test < len(present):
        raise ValueError(
            "a stratified %g/%g split needs at least 2 samples of every class and %d on each "
            "side (%d samples, the rarest class has %d)"
            % (train_fraction, 1 - train_fraction, len(present), len(y), present.min())
        )
    train, test = train_test_split(index, train_size=train_fraction, random_state=seed,
                                   stratify=y)  # fmt: skip
    return np.sort(train), np.sort(test)


def summarize(values):
    values = np.asarray(values, dtype=np.float64)
    return {"mean": float(values.mean()), "std": float(values.std()), "values": values.tolist()}


def tables(runs):
    """Table I and Table II (mean, std over repeats) from the run results, with the paper's."""

    def pick(model, task, sensors):
        return [r for r in runs if (r["model"], r["task"], r["sensors"]) == (model, task, sensors)]

    table1, table2 = {}, {}
    for model in PAPER_TABLE1:
        for task in ("object", "object-pose"):
            chosen = pick(model, task, "all")
            if chosen:
                entry = summarize([r["accuracy"] for r in chosen])
                entry["seconds"] = summarize([r["seconds"] for r in chosen])
                entry["paper"] = dict(zip(("mean", "std"), PAPER_TABLE1[model][task]))
                table1.setdefault(model, {})[task] = entry
    for sensors, paper in PAPER_TABLE2.items():
        chosen = pick(ABLATION_MODEL, ABLATION_TASK, sensors)
        if chosen:
            entry = summarize([r["accuracy"] for r in chosen])
            entry["seconds"] = summarize([r["seconds"] for r in chosen])
            entry["paper"] = dict(zip(("mean", "std"), paper))
            table2[sensors] = entry
    return table1, table2


def jobs(labels, runs, repeats, train_fraction, seed, options):
    """The Jobs of every run of `runs` (plan()) in each repeat; labels: {task: y}."""
    out = []
    for repeat in range(repeats):
        splits = {task: split(y, train_fraction, seed + repeat) for task, y in labels.items()}
        for model, task, sensors in runs:
            train, test = splits[task]
            out.append(Job(model, task, sensors, repeat, seed + repeat, train, test, options))
    return out


def evaluate(source, models, tasks, ablation=False, repeats=5, train_fraction=0.7, seed=0,
             options=None, engine=None, store=None, on_run=None, on_start=None):  # fmt: skip
    """Every run of plan() for each repeat; returns the results dict (JSON-ready).

    engine (engines.py; None: Serial) trains the runs; store (runstore.RunStore, opened)
    keeps each finished run as it ends and gives back those an earlier, interrupted
    evaluation finished, which are not trained again. on_run(result, counts) after each run,
    on_start(job, counts) as one begins (or is submitted to a cluster); counts: {"done",
    "running", "submitted" (to a cluster, not known to run yet), "total", "reused"}.
    """
    options = dict(options or {})
    engine = engine or Serial()
    t0 = time.perf_counter()
    runs = plan(models, tasks, ablation)
    labels = {task: source.labels(task)[0] for task in {t for _, t, _ in runs}}
    planned = jobs(labels, runs, repeats, train_fraction, seed, options)
    finished = store.done([job.name for job in planned]) if store is not None else {}
    todo = [job for job in planned if job.name not in finished]
    counts = {"done": len(finished), "running": 0, "submitted": 0, "total": len(planned),
              "reused": len(finished)}  # fmt: skip

    def started(kind, job):  # "start": training here; "submit": queued on a cluster
        counts["running" if kind == "start" else "submitted"] += 1
        if on_start is not None:
            on_start(job, counts)

    def inputs_of(key):
        kind, task, sensors = key
        return source.inputs("snn" if kind == "spikes" else "raw", task, sensors,
                             options.get("bin_ms"))  # fmt: skip

    scratch = store.folder / "inputs" if store is not None else None
    for job, result in engine.run(todo, inputs_of, started, scratch):
        if store is not None:
            store.save(job.name, result)
        finished[job.name] = result
        counts["done"] += 1
        counts["running" if counts["running"] else "submitted"] -= 1
        if on_run is not None:
            on_run(result, counts)
    results = [finished[job.name] for job in planned]
    table1, table2 = tables(results)
    return {
        "settings": dict(
            options,
            repeats=repeats,
            train_fraction=train_fraction,
            seed=seed,
            models=list(models),
            tasks=list(tasks),
            ablation=bool(ablation),
            **engine.describe(),
        ),
        "table1": table1,
        "table2": table2,
        "runs": results,
        "reused_runs": counts["reused"],
        "wall_time_s": time.perf_counter() - t0,
    }
