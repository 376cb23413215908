"""The streaming classifier of a live trial: a trained SNN (a model file from neurohand train)
stepped bin by bin with its state carried (snn.Stepper), so that after every bin there is a
current decision: the class whose output neuron has fired most since the trial began, and
its confidence: softmax(counts / T)_k with the model's calibrated temperature T
(training/calibration.py; 0 before any output spike), or, for a model file without one,
that class's share of the output spikes. The result after the last bin equals the batch
network on the whole trial (the Stepper's guarantee).
"""

import numpy as np
import torch

from ..snn import Stepper
from ..training.calibration import probabilities


def class_confidences(counts, temperature):
    """(..., classes) confidences of output spike counts so far: softmax(counts / T) with the
    model's temperature, or each class's share of the spikes for a model without one; zero
    where there is no output spike yet."""
    counts = np.asarray(counts, dtype=np.float64)
    total = counts.sum(axis=-1, keepdims=True)
    if temperature is None:
        p = counts / np.maximum(total, 1e-12)
    else:
        p = probabilities(counts, temperature)
    return np.where(total > 0, p, 0.0)


class LiveClassifier:
    def __init__(self, model, classifier):
        """model: the model-file dict, classifier: its estimator (training.modelfile.load)."""
        if model["model"] != "snn":
            raise ValueError("live classification needs a spiking model, not %s" % model["model"])
        self.classes = list(model["classes"])
        self.channels = list(model["inputs"]["channels"])
        self.bin_ms = float(model["inputs"]["bin_ms"])
        self.stepper = Stepper(classifier.network_)
        self.temperature = getattr(classifier, "temperature_", None)
        self.bins = 0

    def reset(self):
        self.stepper.reset()
        self.bins = 0

    def feed(self, counts):
        """counts (channels, n) of the trial's next n bins."""
        if counts.shape[1] == 0:
            return
        self.stepper.run(torch.from_numpy(counts)[None])
        self.bins += counts.shape[1]

    def decision(self):
        """(class name, confidence, output spikes so far)."""
        if self.stepper.counts is None:
            return self.classes[0], 0.0, 0
        counts = self.stepper.counts[0].numpy()
        k = int(counts.argmax())
        confidence = class_confidences(counts, self.temperature)[k]
        return self.classes[k], float(confidence), int(counts.sum())


class SubsetClassifier:
    """A LiveClassifier fed the bins of a larger channel list (another model's inputs),
    reading its own channels among them: the fallback that takes over when a sensor is lost
    (runner.py), trained without that sensor's channels."""

    def __init__(self, classifier, channels):
        index = {c: k for k, c in enumerate(channels)}
        missing = [c for c in classifier.channels if c not in index]
        if missing:
            raise ValueError("the fallback model reads %d channels the main model does not "
                             "(%s, ...)" % (len(missing), missing[0]))  # fmt: skip
        self.classifier = classifier
        self.columns = np.array([index[c] for c in classifier.channels], dtype=np.int64)
        self.channels = list(channels)
        self.classes = classifier.classes
        self.bin_ms = classifier.bin_ms

    @property
    def bins(self):
        return self.classifier.bins

    def reset(self):
        self.classifier.reset()

    def feed(self, counts):
        self.classifier.feed(np.ascontiguousarray(counts[self.columns]))

    def decision(self):
        return self.classifier.decision()
