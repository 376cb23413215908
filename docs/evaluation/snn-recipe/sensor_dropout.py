"""The twelfth round (docs/evaluation/snn-recipe/README.md): the demo's model (object task,
early weight 4, 12 epochs) trained on the demo's training folder with sensor dropout P
(training/estimator.py) of the live sources SOURCES (skin, optoforce or both, "+"-joined),
then scored on fresh grasps of new placements, as they are and with the skin silenced (its
inputs 0, what a lost skin gives live). Prints one RESULT line.

    python docs/evaluation/snn-recipe/sensor_dropout.py P SOURCES SEED TRAIN TEST [TEST ...]

TRAIN: the demo's `neurohand-demo/train-10x3-seed11`; TEST: folders of
`simulate grasp --sessions 3` (the README's 504 fresh grasps: `--trials-per-pose 1 --seed
2027` and `--trials-per-pose 3 --seed 2028`).
"""

import json
import sys

import torch

from neurohand.layout import source_columns
from neurohand.training.data import Source
from neurohand.training.estimator import Classifier


def main(p, sources, seed, train_folder, test_folders):
    torch.set_num_threads(1)
    train = Source(train_folder).spikes("object", "all", 40.0)
    names = sources.split("+")
    columns = source_columns(train.groups, names)
    skin = source_columns(train.groups, ["skin"])[0]
    clf = Classifier("snn", epochs=12, seed=seed, patience=12, settings={"early_weight": 4.0},
                     source_dropout=p, sources=columns)  # fmt: skip
    clf.fit(train.X, train.y, n_classes=len(train.classes))
    result = {"p": p, "sources": names, "seed": seed,
              "val": max(h["val_accuracy"] for h in clf.history_)}  # fmt: skip
    for folder in test_folders:
        test = Source(folder).spikes("object", "all", 40.0)
        if test.channels != train.channels:
            raise SystemExit("%s: other input channels than the training folder" % folder)
        silenced = test.X.copy()
        silenced[:, skin] = 0
        result[folder] = {"n": len(test.y), "clean": clf.score(test.X, test.y),
                          "no_skin": clf.score(silenced, test.y)}  # fmt: skip
    print("RESULT", json.dumps(result), flush=True)


if __name__ == "__main__":
    if len(sys.argv) < 6:
        raise SystemExit(__doc__)
    main(float(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5:])
