"""A trainable classifier with scikit-learn's fit / predict, for any of the three networks.

Training (fit): Adam on mini-batches, the kind's loss (networks.py), with the learning rate
annealed over the epoch budget (schedule "cosine": rate r0 (1 + cos(pi e / epochs)) / 2 in
epoch e = 0, 1, ...; "constant" keeps r0). A stratified part of the
training samples (val_fraction) is held out for validation; after each epoch the validation
accuracy decides: the best epoch's weights are kept (and written to `checkpoint`, if given),
and training stops after `patience` epochs without improvement or at `epochs`. An epoch as
good as the best counts as an improvement: of equally good epochs the later, trained further
down the annealed learning rate, is kept (a validation part of a hundred-odd samples ties
often; counting a tie as no progress stopped runs at epoch 7 with the rate still high). Then a
temperature for the confidences is fitted on the validation part (calibration.py). With
val_fraction 0 every epoch counts as the best (no early stopping). The baselines'
standardiser and the SNN's input gains and mean counts (input_centre) are fitted on the
training part only.

Inputs X are numpy float32: (samples, channels, bins) spike counts for the SNN, (samples,
time, channels) raw values for the baselines (data.py prepares both). Everything is seeded:
the split, the initial weights, the batch order.

Sensor dropout for the SNN (`source_dropout` p > 0, with `sources` the input columns of each sensor
that can fail live): in every training batch each sample, with probability p, has one of
the sources (drawn uniformly) silenced for its whole trial, its inputs set to 0: what a
lost sensor gives the network live (the encoders read zero force, so its receptors stay
silent). So one model keeps classifying when a sensor is unplugged, without a fallback
model (modality dropout: Neverova et al., IEEE TPAMI 38, 2016, `[moddrop]` in
docs/references.md). Validation, calibration and the input gains use the inputs as they are.

Fine-tuning the SNN (`init`, a fitted Classifier with the same settings): training starts
from its weights, not from a random draw; `init_columns` names, for each input of X, the
init network's input it is (a subset: a model without a lost sensor's inputs starts from
the full model's weights of the others). The input gains are fitted on X as always.
"""

import copy
import math
import time

import numpy as np
import torch
from sklearn.model_selection import train_test_split

from ..baselines.inputs import Standardizer
from ..snn import input_gains
from . import calibration, networks

DEFAULT_LEARNING_RATE = {"snn": 1e-3, "lstm": 1e-3, "transformer": 1e-3}
# The SNN takes four times as many (smaller) steps per epoch: at batch 32 it is still far
# from converged when the baselines level off (docs/evaluation/snn-recipe); the baselines
# keep 32, where they train fastest per second on a CPU.
DEFAULT_BATCH_SIZE = {"snn": 8, "lstm": 32, "transformer": 32}
SCHEDULES = ("cosine", "constant")
DEFAULT_EPOCHS = 12
DEFAULT_PATIENCE = 4


class Classifier:
    def __init__(self, model="snn", epochs=DEFAULT_EPOCHS, learning_rate=None, batch_size=None,
                 val_fraction=0.15, patience=DEFAULT_PATIENCE, seed=0, settings=None, progress=None,
                 checkpoint=None, device="cpu", schedule="cosine", source_dropout=0.0,
                 sources=(), init=None, init_columns=None):  # fmt: skip
        self.model = model
        self.epochs = epochs
        self.learning_rate = learning_rate
        self.batch_size = batch_size
        self.val_fraction = val_fraction
        self.patience = patience
        self.seed = seed
        self.settings = settings
        self.progress = progress
        self.checkpoint = checkpoint
        self.device = device
        self.schedule = schedule
        self.source_dropout = source_dropout
        self.sources = sources
        self.init = init
        self.init_columns = init_columns

    # -- fitting --------------------------------------------------------------------------

    def _check_params(self):
        networks.check_kind(self.model)
        if self.epochs < 1 or (self.batch_size is not None and self.batch_size < 1):
            raise ValueError("epochs and batch_size must be >= 1")
        if self.schedule not in SCHEDULES:
            raise ValueError("schedule must be one of %s" % ", ".join(SCHEDULES))
        if not 0 <= self.val_fraction < 1:
            raise ValueError("val_fraction must be in [0, 1)")
        if not 0 <= self.source_dropout < 1:
            raise ValueError("source_dropout must be in [0, 1)")
        if self.source_dropout and self.model != "snn":
            raise ValueError("source_dropout is for the SNN, whose lost sensor reads 0 spikes")
        if self.source_dropout and not any(len(c) for c in self.sources):
            raise ValueError("source_dropout needs the sources' input columns (sources)")
        if self.device not in ("cpu", "cuda", "auto"):
            raise ValueError("device must be 'cpu', 'cuda' or 'auto'")
        if self.device == "cuda" and not torch.cuda.is_available():
            raise ValueError("device 'cuda' asked for, but torch sees no CUDA device")

    def _torch_device(self):
        """auto: a GPU where torch sees one (the SNN then runs its plain torch loops there)."""
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return torch.device(self.device)

    def fit(self, X, y, n_classes=None):
        self._check_params()
        X = np.asarray(X, dtype=np.float32)
        y = np.asarray(y, dtype=np.int64)
        if X.ndim != 3 or len(X) != len(y):
            raise ValueError("X must be (samples, ., .) with one label per sample")
        self._check_sources(X)
        if len(np.unique(y)) < 2:
            raise ValueError("training needs samples of at least two classes")
        self.n_classes_ = int(n_classes if n_classes is not None else y.max() + 1)
        self.settings_ = networks.settings_for(self.model, self.settings)
        rate = self.learning_rate or DEFAULT_LEARNING_RATE[self.model]
        self.learning_rate_ = rate
        self.batch_size_ = self.batch_size or DEFAULT_BATCH_SIZE[self.model]
        torch.manual_seed(self.seed)
        X_train, X_val, y_train, y_val = self._split(X, y)
        self.standardizer_ = None
        if self.model != "snn":
            self.standardizer_ = Standardizer().fit(X_train)
        n_inputs = X.shape[1] if self.model == "snn" else X.shape[2]
        self.n_inputs_ = int(n_inputs)
        self.network_ = networks.build(self.model, n_inputs, self.n_classes_, self.settings_)
        rule = networks.input_gain_rule(self.settings_) if self.model == "snn" else None
        if self.init is not None:
            self._start_from_init()
        if rule:
            self.network_.set_input_gain(input_gains(X_train, rule))
        if self.model == "snn" and self.settings_["input_centre"]:
            self.network_.set_input_centre(X_train.mean(axis=(0, 2)))
        self.device_ = str(self._torch_device())
        self.network_.to(self.device_)
        optimizer = torch.optim.Adam(self.network_.parameters(), lr=rate)
        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, self._rate_factor)
        train_t = torch.from_numpy(self._prepare(X_train))
        val_t = torch.from_numpy(self._prepare(X_val)) if len(X_val) else None
        generator = np.random.default_rng(self.seed)
        self.history_, best, stale = [], (-1.0, None), 0
        for epoch in range(1, self.epochs + 1):
            t0 = time.perf_counter()
            train_loss, train_acc = self._epoch(train_t, y_train, optimizer, generator)
            scheduler.step()
            val_acc = self._accuracy(val_t, y_val) if val_t is not None else train_acc
            record = {"epoch": epoch, "train_loss": train_loss, "train_accuracy": train_acc,
                      "val_accuracy": val_acc, "seconds": time.perf_counter() - t0}  # fmt: skip
            self.history_.append(record)
            improved = val_acc >= best[0] or val_t is None
            if improved:
                best, stale = (val_acc, copy.deepcopy(self.network_.state_dict())), 0
                self.best_epoch_ = epoch
                if self.checkpoint is not None:
                    self.checkpoint(self)
            else:
                stale += 1
            if self.progress is not None:
                self.progress(record)
            if val_t is not None and stale >= self.patience:
                break
        self.network_.load_state_dict(best[1])
        self.network_.eval()
        # confidences calibrated on the validation part (the training part without one)
        X_cal, y_cal = (val_t, y_val) if val_t is not None else (train_t, y_train)
        scores = networks.scores(self.model, self._outputs(X_cal)).numpy()
        self.temperature_ = calibration.fit_temperature(scores, y_cal)
        return self

    def _start_from_init(self):
        """The init network's weights, its first layer's columns of init_columns."""
        init = self.init
        if self.model != "snn":
            raise ValueError("init (fine-tuning) is for the SNN")
        if getattr(init, "model", None) != self.model or not hasattr(init, "network_"):
            raise ValueError("init must be a fitted %s Classifier" % self.model)
        columns = self.init_columns
        if columns is None:
            columns = range(init.n_inputs_)
        columns = torch.as_tensor(list(columns), dtype=torch.int64)
        if len(columns) != self.n_inputs_ or (
            len(columns) and not 0 <= int(columns.min()) <= int(columns.max()) < init.n_inputs_
        ):
            raise ValueError("init_columns must name one of init's %d inputs for each of the "
                             "%d inputs" % (init.n_inputs_, self.n_inputs_))  # fmt: skip
        if init.n_classes_ != self.n_classes_ or init.settings_ != self.settings_:
            raise ValueError("init's classes and settings must be this classifier's")
        state = {k: v.detach().clone() for k, v in init.network_.state_dict().items()}
        first = self._first_weight_key(state)
        state[first] = state[first][:, columns.to(state[first].device)]
        for key, value in self.network_.state_dict().items():
            if key.endswith(("input_gain", "input_centre")):
                state[key] = value  # fitted on this training part below
        self.network_.load_state_dict(state)

    @staticmethod
    def _first_weight_key(state):
        """The key of the weights that read the inputs: the first weight matrix."""
        return next(k for k, v in state.items() if k.endswith("weight") and v.ndim == 2)

    def _check_sources(self, X):
        width = X.shape[1]
        for columns in self.sources:
            if len(columns) and (min(columns) < 0 or max(columns) >= width):
                raise ValueError("a source's input columns must lie in 0..%d" % (width - 1))

    def _drop_sources(self, batch, generator):
        """The batch with, per sample with probability source_dropout, one source's input
        columns set to 0 (a copy; the training tensor stays as it is)."""
        sources = [np.asarray(c, dtype=np.int64) for c in self.sources if len(c)]
        dropped = generator.random(len(batch)) < self.source_dropout
        which = generator.integers(len(sources), size=len(batch))
        if not dropped.any():
            return batch
        batch = batch.clone()
        for k in np.flatnonzero(dropped):
            batch[k, torch.from_numpy(sources[which[k]])] = 0.0
        return batch

    def _rate_factor(self, epoch):
        """The learning rate of epoch (0-based) relative to the initial one."""
        if self.schedule == "constant":
            return 1.0
        return 0.5 * (1.0 + math.cos(math.pi * epoch / self.epochs))

    def _split(self, X, y):
        if self.val_fraction == 0:
            return X, X[:0], y, y[:0]
        counts = np.bincount(y)
        present = counts[counts > 0]
        n_val = int(np.ceil(self.val_fraction * len(y)))
        # stratified where every class can be on both sides, else a plain random split
        stratify = y if present.min() >= 2 and n_val >= len(present) else None
        return train_test_split(X, y, test_size=self.val_fraction, random_state=self.seed,
                                stratify=stratify)  # fmt: skip

    def _prepare(self, X):
        if self.standardizer_ is None:
            return np.ascontiguousarray(X, dtype=np.float32)
        return self.standardizer_.transform(X)

    def _epoch(self, X, y, optimizer, generator):
        self.network_.train()
        order = generator.permutation(len(y))
        total, correct = 0.0, 0
        for start in range(0, len(order), self.batch_size_):
            idx = order[start : start + self.batch_size_]
            device = next(self.network_.parameters()).device
            labels = torch.from_numpy(y[idx]).to(device)
            batch = X[idx]
            if self.source_dropout:
                batch = self._drop_sources(batch, generator)
            output = self.network_(batch.to(device))
            batch_loss = networks.loss(self.model, output, labels, self.settings_)
            if not torch.isfinite(batch_loss):
                raise ValueError(
                    "training diverged: the loss became %s (a lower --lr, or inputs with "
                    "NaN or infinite values?)" % float(batch_loss.detach())
                )
            optimizer.zero_grad()
            batch_loss.backward()
            optimizer.step()
            total += float(batch_loss.detach())
            pred = networks.scores(self.model, output.detach()).argmax(dim=-1)
            correct += int((pred == labels).sum().cpu())
        return total / len(y), correct / len(y)

    def _accuracy(self, X, y):
        return float((self._predict_tensor(X) == torch.from_numpy(y)).float().mean())

    # -- using ----------------------------------------------------------------------------

    @torch.no_grad()
    def _outputs(self, X, batch_size=64):
        was_training = self.network_.training
        device = next(self.network_.parameters()).device
        self.network_.eval()
        try:
            return torch.cat([self.network_(X[i : i + batch_size].to(device)).cpu()
                              for i in range(0, len(X), batch_size)])  # fmt: skip
        finally:
            self.network_.train(was_training)

    def _predict_tensor(self, X):
        return networks.scores(self.model, self._outputs(X)).argmax(dim=-1)

    def _check_fitted(self):
        if not hasattr(self, "network_"):
            raise RuntimeError("Classifier is not fitted: call fit first")

    def predict(self, X):
        """Class index of each sample."""
        self._check_fitted()
        X = torch.from_numpy(self._prepare(np.asarray(X, dtype=np.float32)))
        return self._predict_tensor(X).numpy()

    def predict_proba(self, X):
        """(samples, classes) confidences: softmax(scores / temperature_), calibrated on the
        validation part (calibration.py); networks.confidence for a model file without one."""
        self._check_fitted()
        X = torch.from_numpy(self._prepare(np.asarray(X, dtype=np.float32)))
        outputs = self._outputs(X)
        if getattr(self, "temperature_", None) is None:
            return networks.confidence(self.model, outputs).numpy()
        scores = networks.scores(self.model, outputs).numpy()
        return calibration.probabilities(scores, self.temperature_).astype(np.float32)

    def score(self, X, y):
        return float((self.predict(X) == np.asarray(y)).mean())
