"""Evaluation benchmark: the same evaluation trained serially and by worker processes, side
by side in one run, on a dataset you give (--data).

The data are encoded once, before either is timed. The serial evaluation runs in this
process with torch's threads as they are (every CPU: what `neurohand evaluate` does without
--workers); the parallel one with --workers processes, the CPUs shared out among them (what
`--workers N` does), its time including the input files it writes for them.

    serial_s, parallel_s      wall time of each
    speedup                   serial_s / parallel_s
    identical_runs            runs whose results (accuracy, confusion, every epoch's loss and
                              accuracies) are bit for bit the serial one's; with different
                              threads per run the baselines' matrix products may differ in
                              the last bits, and then whole runs can (--serial-threads set to
                              the workers' threads makes them equal)
"""

import time

from ..training.names import DEFAULT_BIN_MS, MODEL_KINDS, TASKS

NAME = "evaluate"
HELP = "an evaluation serially and with worker processes, side by side"


def add_arguments(parser):
    parser.add_argument("--data", required=True, metavar="DIR|SPIKES.npz")
    parser.add_argument("--models", default=",".join(MODEL_KINDS))
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--ablation", action="store_true")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--serial-threads", type=int, help="torch threads of the serial runs")


def run(args):
    # here, not at the top: `neurohand bench` and its other benchmarks start without torch
    import torch

    from ..training import engines
    from ..training.data import Source
    from ..training.evaluate import evaluate, plan
    from ..training.runs import comparable

    models, tasks = args.models.split(","), args.tasks.split(",")
    if set(models) - set(MODEL_KINDS) or set(tasks) - set(TASKS):
        raise ValueError("--models from %s, --tasks from %s" % (MODEL_KINDS, tuple(TASKS)))
    if min(args.repeats, args.epochs, args.workers) < 1:
        raise ValueError("--repeats, --epochs and --workers must be >= 1")
    source = Source(args.data)
    bin_ms = None if source.tensor is not None else DEFAULT_BIN_MS
    options = {"epochs": args.epochs, "bin_ms": bin_ms, "device": "cpu"}
    for model, task, sensors in plan(models, tasks, args.ablation):  # encode before timing
        source.inputs(model, task, sensors, options["bin_ms"])
    timed = {}
    for name, engine in (("serial", engines.Serial(args.serial_threads)),
                         ("parallel", engines.Processes(args.workers))):  # fmt: skip
        t0 = time.perf_counter()
        timed[name] = evaluate(source, models, tasks, args.ablation, args.repeats,
                               options=options, engine=engine)  # fmt: skip
        timed[name]["wall_time_s"] = time.perf_counter() - t0
    serial, parallel = timed["serial"], timed["parallel"]
    same = sum(comparable(a) == comparable(b) for a, b in zip(serial["runs"], parallel["runs"]))
    return {
        "runs": len(serial["runs"]),
        "workers": args.workers,
        "serial_threads_per_run": args.serial_threads or torch.get_num_threads(),
        "parallel_threads_per_run": engines.Processes(args.workers).threads,
        "serial_s": round(serial["wall_time_s"], 1),
        "parallel_s": round(parallel["wall_time_s"], 1),
        "speedup": round(serial["wall_time_s"] / parallel["wall_time_s"], 2),
        "identical_runs": "%d of %d" % (same, len(serial["runs"])),
        "accuracy_serial": _means(serial),
        "accuracy_parallel": _means(parallel),
    }


def _means(results):
    return {"%s/%s" % (m, t): round(e["mean"], 4) for m, tasks in results["table1"].items()
            for t, e in tasks.items()}  # fmt: skip
