"""Model files: a trained classifier with everything needed to use it, loadable without
unpickling code (torch.load(weights_only=True) accepts only tensors and plain containers).

A model file (torch.save of one dict) holds

    format, version    "neurohand-model", 1
    model              "snn" | "lstm" | "transformer"
    settings           the network's settings (training/networks.py), n_inputs, n_classes
    state_dict         the trained weights
    classes            class names, in output order
    task               "object" | "object-pose"
    inputs             how the inputs were made (data.py Inputs.spec: "spikes" with bin_ms,
                       or "raw" with rate_hz) and the input channel names, in order
    standardizer       {"mean": tensor, "scale": tensor} for the baselines, else absent
    temperature        of the calibrated confidences (training/calibration.py); absent in
                       files written before it (their confidences are networks.confidence)
    training           epochs run, the best epoch, the learning rate, the seed, the sensor
                       dropout and the inputs it silenced, the history
"""

import zipfile
import zlib

import numpy as np
import torch

from ..atomicfile import WriteError, atomic_file
from ..baselines.inputs import Standardizer
from . import networks
from .estimator import Classifier

MODEL_FORMAT = "neurohand-model"
MODEL_VERSION = 1


class ModelFileError(Exception):
    """A model file that cannot be used; str() names the file."""


def to_dict(classifier, classes, task, inputs_spec, channels):
    """The model-file dict of a fitted estimator.Classifier."""
    out = {
        "format": MODEL_FORMAT,
        "version": MODEL_VERSION,
        "model": classifier.model,
        "settings": classifier.settings_,
        "n_inputs": classifier.n_inputs_,
        "n_classes": classifier.n_classes_,
        "state_dict": {
            k: v.detach().cpu().clone() for k, v in classifier.network_.state_dict().items()
        },
        "classes": list(classes),
        "task": task,
        "inputs": dict(inputs_spec, channels=list(channels)),
        "training": {
            "epochs_run": len(classifier.history_),
            "best_epoch": getattr(classifier, "best_epoch_", None),
            "learning_rate": classifier.learning_rate_,
            "batch_size": classifier.batch_size_,
            "schedule": classifier.schedule,
            "seed": classifier.seed,
            "sensor_dropout": float(classifier.source_dropout),
            "dropout_inputs": [[int(k) for k in c] for c in classifier.sources]
            if classifier.source_dropout
            else [],
            "history": classifier.history_,
        },
    }
    if getattr(classifier, "temperature_", None) is not None:
        out["temperature"] = float(classifier.temperature_)
    if classifier.standardizer_ is not None:
        out["standardizer"] = {
            "mean": torch.from_numpy(np.asarray(classifier.standardizer_.mean_)),
            "scale": torch.from_numpy(np.asarray(classifier.standardizer_.scale_)),
        }
    return out


def save(path, model_dict):
    """Write atomically: a crash while saving leaves the previous file."""
    with atomic_file(path) as f:
        try:
            torch.save(model_dict, f)
        except RuntimeError as error:  # torch's zip writer reports a failed write so
            raise WriteError.of(path, error) from None


def _check_archive(path):
    """A model file is torch's zip archive: refuse anything else, and a damaged one (a
    member whose CRC fails), before torch reads it, which checks no CRC."""
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()
    except FileNotFoundError:
        raise ModelFileError("%s: no such file" % path) from None
    except IsADirectoryError:
        raise ModelFileError("%s: a folder, not a model file" % path) from None
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError) as error:
        first = str(error).split("\n")[0]
        raise ModelFileError("%s: not a model file (%s)" % (path, first)) from None
    if damaged is not None:
        raise ModelFileError("%s: damaged (%s fails its CRC check)" % (path, damaged))


def _check_fit(path, d):
    """The class list, the channel list and the bin width must fit the weights."""
    n_inputs, n_classes = d.get("n_inputs"), d.get("n_classes")
    classes, inputs = d.get("classes"), d.get("inputs")
    if not isinstance(classes, list) or len(classes) != n_classes:
        raise ModelFileError("%s: inconsistent model file (%s classes for %s outputs)"
                             % (path, len(classes) if isinstance(classes, list) else "no",
                                n_classes))  # fmt: skip
    if not isinstance(inputs, dict):
        raise ModelFileError("%s: inconsistent model file (no inputs record)" % path)
    channels = inputs.get("channels")
    if channels is not None and (not isinstance(channels, list) or len(channels) != n_inputs):
        raise ModelFileError("%s: inconsistent model file (%s channels for %s inputs)"
                             % (path, len(channels) if isinstance(channels, list) else "no",
                                n_inputs))  # fmt: skip
    bin_ms = inputs.get("bin_ms")
    if bin_ms is not None and (isinstance(bin_ms, bool) or not isinstance(bin_ms, (int, float))
                               or not 0 < bin_ms < float("inf")):  # fmt: skip
        raise ModelFileError("%s: inconsistent model file (bin width %r)" % (path, bin_ms))


def load(path):
    """(model dict, estimator.Classifier ready to predict); ModelFileError when the file is
    missing, not a model file, damaged, of another version, or inconsistent."""
    _check_archive(path)
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ModelFileError("%s: no such file" % path) from None
    except Exception as error:  # torch raises many kinds for a file that is not its own
        first = str(error).strip().split("\n")[0][:120]
        raise ModelFileError("%s: not a readable model file (%s)" % (path, first)) from None
    if not isinstance(d, dict) or d.get("format") != MODEL_FORMAT:
        raise ModelFileError("%s: not a %s file" % (path, MODEL_FORMAT))
    if d.get("version") != MODEL_VERSION:
        raise ModelFileError("%s: model format version %r (this neurohand reads %d)"
                             % (path, d.get("version"), MODEL_VERSION))  # fmt: skip
    _check_fit(path, d)
    try:
        return d, _classifier(d)
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        first = str(error).strip().split("\n")[0][:160]
        raise ModelFileError("%s: inconsistent model file (%s)" % (path, first)) from None


def _classifier(d):
    settings = dict(networks.LEGACY_SETTINGS[networks.check_kind(d["model"])], **d["settings"])
    c = Classifier(d["model"], settings=settings)
    c.settings_ = networks.settings_for(d["model"], settings)
    c.n_inputs_, c.n_classes_ = int(d["n_inputs"]), int(d["n_classes"])
    c.network_ = networks.build(d["model"], c.n_inputs_, c.n_classes_, c.settings_)
    c.network_.load_state_dict(d["state_dict"])
    c.network_.eval()
    c.standardizer_ = None
    if "standardizer" in d:
        s = Standardizer()
        s.mean_ = d["standardizer"]["mean"].numpy()
        s.scale_ = d["standardizer"]["scale"].numpy()
        s.n_features_in_ = len(s.mean_)
        c.standardizer_ = s
    c.history_ = d.get("training", {}).get("history", [])
    c.temperature_ = float(d["temperature"]) if "temperature" in d else None
    return c
