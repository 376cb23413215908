"""The streaming classifier of a live trial: a trained SNN (a model file from neurohand train)
stepped bin by bin with its state carried (snn.Stepper), so that after every bin there is a
current decision: the class whose output neuron has fired most since the trial began, and
its confidence: softmax(counts / T)_k with the model's calibrated temperature T
(training/calibration.py; 0 before any output spike), or, for a model file without one,
that class's share of the output spikes. The result after the last bin equals the batch
network on the whole trial (the Stepper's guarantee).

A source lost while a trial is in progress leaves two opinions of that trial: the main
model's on the bins it had before the loss, and the fallback's (a model trained without the
source) on the whole trial without it. JointDecision multiplies their class probabilities
(a product of experts, renormalised): where the main model had little of the trial its
probabilities are near uniform and the fallback decides; where it had most of it, it weighs
in (docs/evaluation/snn-recipe, twelfth round: on fresh grasps within 1.5 points of the
better of the two wherever in the trial the skin was lost, above both at half).
"""

import numpy as np
import torch

from ..snn import Stepper
from ..training.calibration import probabilities


def class_probabilities(counts, temperature):
    """(..., classes) probabilities of output spike counts so far: softmax(counts / T) with
    the model's temperature, or each class's share of the spikes for a model without one;
    uniform where there is no output spike yet (predict_proba's, on the same counts)."""
    counts = np.asarray(counts, dtype=np.float64)
    total = counts.sum(axis=-1, keepdims=True)
    if temperature is not None:
        return probabilities(counts, temperature)
    uniform = np.full_like(counts, 1.0 / counts.shape[-1])
    return np.where(total > 0, counts / np.maximum(total, 1e-12), uniform)


def class_confidences(counts, temperature):
    """class_probabilities, but zero where there is no output spike yet: a decision shown
    before the network has said anything has no confidence."""
    counts = np.asarray(counts, dtype=np.float64)
    total = counts.sum(axis=-1, keepdims=True)
    return np.where(total > 0, class_probabilities(counts, temperature), 0.0)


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

    def counts(self):
        """(classes,) output spikes since the trial began."""
        if self.stepper.counts is None:
            return np.zeros(len(self.classes))
        return self.stepper.counts[0].numpy()

    def probabilities(self):
        """(classes,) class probabilities so far (uniform before any output spike)."""
        return class_probabilities(self.counts(), self.temperature)

    def decision(self):
        """(class name, confidence, output spikes so far)."""
        counts = self.counts()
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

    def probabilities(self):
        return self.classifier.probabilities()

    def decision(self):
        return self.classifier.decision()


class JointDecision:
    """The trial in progress when a source is lost, judged on all it gave:

        p(y) ~ p_main(y | before) p_fallback(y | whole trial) / p_fallback(y | before)

    the main model's class probabilities on the bins before the loss (held), times the
    fallback's on the trial without the source (fed on), divided by the fallback's on the bins
    before the loss (what it holds when this is made: the runner re-feeds it the trial so far
    first), so that the other sources' evidence before the loss, which both models saw, counts
    once; renormalised. Exact where what the other sources show after the loss tells nothing
    more about the class given what they and the lost source showed before. Its decision the
    product's argmax, its confidence the product's probability there. Fed the main model's
    channels, like the fallback."""

    def __init__(self, held, fallback):
        if list(held.classes) != list(fallback.classes):
            raise ValueError("the fallback model must have the main model's classes")
        self.held = np.asarray(held.probabilities(), dtype=np.float64)
        self.fallback = fallback
        self.fallback_before = np.asarray(fallback.probabilities(), dtype=np.float64)
        self.channels, self.classes = fallback.channels, fallback.classes
        self.bin_ms = fallback.bin_ms

    @property
    def bins(self):
        return self.fallback.bins

    def reset(self):
        raise RuntimeError("a JointDecision judges one trial; the next starts on the fallback")

    def feed(self, counts):
        self.fallback.feed(counts)

    def probabilities(self):
        fallback = self.fallback.probabilities()
        before = self.fallback_before
        # spike shares (a model file without a temperature) can be 0: such a class's evidence
        # before the loss is not divided out
        joint = self.held * fallback / np.where(before > 0, before, 1.0)
        total = joint.sum()
        # ... and can disagree on every class
        return joint / total if total > 0 else fallback

    def decision(self):
        p = self.probabilities()
        k = int(p.argmax())
        _, _, spikes = self.fallback.decision()
        return self.classes[k], float(p[k]), spikes
