"""The twelfth round (docs/evaluation/snn-recipe/README.md): a skin lost while a grasp is in
progress. For fresh grasps, the skin silenced from a fraction f of the trial's bins on, the
accuracy of (a) the fallback on the trial without the skin (what the live runner does: it
re-fed the trial in progress to the fallback before live.decision.JointDecision), (b) the
main model on the partly silenced trial, (c) the more confident of the two (calibrated
confidences), (d) the main model on the bins before the loss alone, (e) (d)'s probabilities
times the fallback's, renormalised (JointDecision: what the runner does now), (f) (e) divided
by the fallback's probabilities on the bins before the loss (so that the evidence without the
skin before the loss, which both models saw, counts once). Trials are cut to the shortest
folder's bins.

    python docs/evaluation/snn-recipe/loss_in_progress.py neurohand-demo/model.pt \\
        neurohand-demo/model-no-skin.pt TEST [TEST ...]
"""

import sys

import numpy as np
import torch

from neurohand.training import modelfile
from neurohand.training.data import Source


def main(main_path, fallback_path, folders):
    torch.set_num_threads(2)
    main_model, main_classifier = modelfile.load(main_path)
    fallback_model, fallback = modelfile.load(fallback_path)
    channels = main_model["inputs"]["channels"]
    keep = [channels.index(c) for c in fallback_model["inputs"]["channels"]]
    skin = [k for k in range(len(channels)) if k not in keep]
    tests = [Source(f).spikes("object", "all", main_model["inputs"]["bin_ms"]) for f in folders]
    bins = min(t.X.shape[2] for t in tests)
    X = np.concatenate([t.X[:, :, :bins] for t in tests])
    y = np.concatenate([t.y for t in tests])
    p_fallback = fallback.predict_proba(X[:, keep])
    print("fallback, the skin absent: %.3f" % (p_fallback.argmax(1) == y).mean())
    for f in (0.0, 0.25, 0.5, 0.6, 0.75, 0.9, 1.0):
        cut = int(f * bins)
        silenced = X.copy()
        silenced[:, skin, cut:] = 0
        p_main = main_classifier.predict_proba(silenced)
        either = np.where(p_main.max(1) >= p_fallback.max(1), p_main.argmax(1),
                          p_fallback.argmax(1))  # fmt: skip
        # before any bin the main model has no output spike: uniform, as live
        p_before = main_classifier.predict_proba(X[:, :, :cut]) if cut else np.ones_like(p_main)
        joint = p_before * p_fallback
        fb_before = fallback.predict_proba(X[:, keep, :cut]) if cut else np.ones_like(p_main)
        once = joint / np.where(fb_before > 0, fb_before, 1.0)  # as JointDecision
        print("skin lost at %.2f of the trial: main %.3f, the more confident %.3f, main on the "
              "bins before %.3f, the two multiplied %.3f, divided by the fallback before %.3f"
              % (f, (p_main.argmax(1) == y).mean(), (either == y).mean(),
                 (p_before.argmax(1) == y).mean(), (joint.argmax(1) == y).mean(),
                 (once.argmax(1) == y).mean()))  # fmt: skip


if __name__ == "__main__":
    if len(sys.argv) < 4:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
