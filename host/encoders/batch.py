"""Batch encoding: every trial of a dataset folder -> one SpikeTensor (dataset/spikes.py),
what `neurohand encode` writes and training reads. The paper's hand's trials go through its
receptor models and the firmware's spindle encoder (trial.py); another hand's streams are
encoded by channel kind (by_kind.py) with a calibration fitted on the folder's trials or
given (a model's). Trials are encoded in parallel, one process per CPU.
"""

import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ..dataset.spikes import SpikeTensor, bin_spikes
from ..dataset.trial import DatasetError
from . import by_kind
from . import trial as trial_encoding


def _encode_one(args):
    path, index, seed, calibration = args
    from ..dataset.manifest import open_dataset  # in the worker process

    dataset = open_dataset(path)
    trial = dataset.load(index)
    try:
        if calibration is None:
            neuron, time_s = trial_encoding.trial_spikes(trial, seed=seed)
        else:
            neuron, time_s = by_kind.encode_trial(trial, calibration, seed=seed)
    except DatasetError as error:  # what the trial's meta gets wrong: name its file
        raise DatasetError("%s: %s" % (dataset.path / dataset.manifest["trials"][index]["file"],
                                       error)) from None  # fmt: skip
    duration = trial.duration_s if calibration is None else by_kind.duration_s(trial)
    return neuron.astype(np.int32), time_s, duration


def encoding_of(dataset, calibration=None):
    """(names, groups, calibration) of a dataset's input neurons: the paper's hand's
    (encoders/trial.py; calibration None), or by kind (encoders/by_kind.py) with the given
    calibration (a model's) or one fitted on the dataset's trials."""
    described = dataset.manifest["streams"]
    if trial_encoding.is_this_hand(described):
        return (*trial_encoding.input_neurons(), None)
    if calibration is None:
        calibration = by_kind.fit(dataset, described)
    by_kind.check_calibration(calibration, described)
    return (*by_kind.neurons(calibration), calibration)


def encode_dataset(dataset, bin_ms=20.0, workers=None, seed=0, progress=None, calibration=None):
    """Encode every trial of an opened dataset (manifest.Dataset) into a SpikeTensor with all
    input neurons (encoding_of); trial i's spindle draws use seed + i. workers: processes
    (default: the CPUs); progress: a callable taking the number of trials done. A stream
    encoded by kind that gives no spike in any trial is a DatasetError naming it."""
    names, groups, calibration = encoding_of(dataset, calibration)
    jobs = [(str(dataset.path), i, seed + i, calibration) for i in range(len(dataset))]
    workers = workers or min(len(jobs), os.cpu_count() or 1) or 1
    results = []
    if workers == 1:
        for job in jobs:
            results.append(_encode_one(job))
            if progress:
                progress(1)
    else:
        # one process per CPU (the encoders are single-threaded)
        pool = ProcessPoolExecutor(workers)
        try:
            for result in pool.map(_encode_one, jobs, chunksize=8):
                results.append(result)
                if progress:
                    progress(1)
        finally:  # a failed trial ends the encoding now, not after every other trial
            pool.shutdown(cancel_futures=True)
    lengths = np.array([int(np.ceil(d * 1000.0 / bin_ms - 1e-9)) for _, _, d in results])
    n_bins = int(lengths.max()) if len(lengths) else 0
    spikes = np.zeros((len(results), len(names), n_bins), dtype=np.uint8)
    for k, (neuron, time_s, _) in enumerate(results):
        spikes[k, :, : lengths[k]] = bin_spikes(neuron, time_s, len(names), int(lengths[k]), bin_ms)
    labels = {}
    for kind, kind_names in dataset.label_sets.items():
        labels[kind] = np.array(
            [kind_names.index(e["labels"][kind]) if e["labels"].get(kind) else -1
             for e in dataset.entries], dtype=np.int64,
        )  # fmt: skip
    meta = {"source": str(dataset.path), "seed": seed}
    if calibration is not None:
        meta["encoding"] = calibration
        _check_every_stream_spikes(spikes, groups)
    return SpikeTensor(spikes, lengths, float(bin_ms), names, groups,
                       dict(dataset.label_sets), labels, meta)  # fmt: skip


def _check_every_stream_spikes(spikes, groups):
    groups = np.asarray(groups)
    for group in dict.fromkeys(groups.tolist()):
        if not spikes[:, groups == group].any():
            raise DatasetError("stream %r gives no spikes in any trial: its channels do not "
                               "change (see its kinds and values)" % group)  # fmt: skip
