"""One run of an evaluation: train a classifier on a split's training side and test it on the
other. A Job names everything the run depends on besides its inputs; run_job is all a worker
process or a Ray task executes, so a run's result is the same wherever it trains, given the
same torch threads (the SNN's kernel does not depend on them; the baselines' matrix products
may, in the last bits).
"""

import time
from dataclasses import dataclass

import numpy as np
import torch
from sklearn.metrics import confusion_matrix

from .calibration import expected_calibration_error
from .estimator import DEFAULT_PATIENCE, Classifier


@dataclass(frozen=True)
class Job:
    model: str
    task: str
    sensors: str
    repeat: int
    seed: int
    train: np.ndarray  # sample indices of the split's two sides
    test: np.ndarray
    options: dict  # evaluate's training options (epochs, learning_rate, ..., device)

    @property
    def name(self):
        """The run's file name in an evaluation folder (runstore.py)."""
        return "%s_%s_%s_r%d" % (self.model, self.task, self.sensors, self.repeat)

    @property
    def inputs_key(self):
        """Which inputs it reads: the SNN's spikes or the baselines' raw channels, per task
        (its labels) and sensor set (its channels)."""
        return ("spikes" if self.model == "snn" else "raw", self.task, self.sensors)


def run_job(job, inputs, threads=None):
    """Train and test one classifier (data.Inputs `inputs`); a JSON-ready result dict.
    threads: torch's intra-op threads for this run (None: as they are)."""
    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        return _run(job, inputs)
    finally:
        torch.set_num_threads(before)


def _run(job, inputs):
    o = job.options
    t0 = time.perf_counter()
    classifier = Classifier(
        job.model, epochs=o["epochs"], learning_rate=o.get("learning_rate"),
        batch_size=o.get("batch_size"), patience=o.get("patience", DEFAULT_PATIENCE),
        seed=job.seed, device=o.get("device", "cpu"), schedule=o.get("schedule", "cosine"),
        settings=o.get("snn_settings") if job.model == "snn" else None,
    )  # fmt: skip
    X, y = inputs.X, inputs.y
    classifier.fit(X[job.train], y[job.train], n_classes=len(inputs.classes))
    proba = classifier.predict_proba(X[job.test])
    predicted = proba.argmax(axis=1)
    seconds = time.perf_counter() - t0
    truth = y[job.test]
    confidence = proba[np.arange(len(truth)), predicted]
    return {
        "model": job.model, "task": job.task, "sensors": job.sensors, "repeat": job.repeat,
        "seed": job.seed, "accuracy": float((predicted == truth).mean()),
        "calibration_error": expected_calibration_error(confidence, predicted == truth),
        "temperature": classifier.temperature_,
        "seconds": seconds, "epochs_run": len(classifier.history_),
        "best_epoch": classifier.best_epoch_, "n_train": len(job.train),
        "n_test": len(job.test), "n_inputs": classifier.n_inputs_, "input": inputs.spec,
        "confusion": confusion_matrix(truth, predicted,
                                      labels=np.arange(len(inputs.classes))).tolist(),
        "classes": inputs.classes, "history": classifier.history_,
        "device": classifier.device_, "threads": torch.get_num_threads(),
    }  # fmt: skip


# What depends on where a run trained, not on what it learned: left out when results are
# compared across engines.
TIMING_FIELDS = ("seconds", "device", "threads")


def comparable(result):
    """A result without its timings (those of its epochs included)."""
    out = {k: v for k, v in result.items() if k not in TIMING_FIELDS}
    out["history"] = [{k: v for k, v in h.items() if k != "seconds"} for h in result["history"]]
    return out
