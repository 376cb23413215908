"""The twelfth round (docs/evaluation/snn-recipe/README.md): the demo's model (object task,
early weight 4, 12 epochs, no sensor dropout) trained on the demo's training folder, then a
model without the skin's inputs fine-tuned from it for each of EPOCHS (estimator.Classifier
init / init_columns, as `neurohand demo` makes its fallback); all scored on fresh grasps of
new placements (the fallbacks on their channels). Prints one RESULT line.

    python docs/evaluation/snn-recipe/finetune.py SEED 2,4 TRAIN TEST [TEST ...]

TRAIN and TEST as in sensor_dropout.py.
"""

import json
import sys
import time

import torch

from neurohand.layout import source_columns
from neurohand.training.data import Source
from neurohand.training.estimator import Classifier


def main(seed, epochs, train_folder, test_folders):
    torch.set_num_threads(1)
    train = Source(train_folder).spikes("object", "all", 40.0)
    skin = set(source_columns(train.groups, ["skin"])[0])
    keep = [k for k in range(len(train.channels)) if k not in skin]
    tests = [Source(f).spikes("object", "all", 40.0) for f in test_folders]
    if any(t.channels != train.channels for t in tests):
        raise SystemExit("a test folder gives other input channels than the training folder")
    n = sum(len(t.y) for t in tests)

    def score(classifier, columns):
        return sum(classifier.score(t.X[:, columns], t.y) * len(t.y) for t in tests) / n

    options = {"seed": seed, "settings": {"early_weight": 4.0}}
    main_model = Classifier("snn", epochs=12, patience=12, **options)
    main_model.fit(train.X, train.y, n_classes=len(train.classes))
    everything = list(range(len(train.channels)))
    result = {"seed": seed, "trials": n, "main": score(main_model, everything)}
    for e in epochs:
        started = time.time()
        fallback = Classifier("snn", epochs=e, patience=e, init=main_model, init_columns=keep,
                              **options)  # fmt: skip
        fallback.fit(train.X[:, keep], train.y, n_classes=len(train.classes))
        result["fine-tuned %d epochs" % e] = {"s": round(time.time() - started),
                                              "no_skin": score(fallback, keep)}  # fmt: skip
    print("RESULT", json.dumps(result), flush=True)


if __name__ == "__main__":
    if len(sys.argv) < 5:
        raise SystemExit(__doc__)
    main(int(sys.argv[1]), [int(e) for e in sys.argv[2].split(",")], sys.argv[3], sys.argv[4:])
