"""Issue 15's time to a stable decision, live against offline on the same grasps: plays
`neurohand demo`'s live grasps (SimulatedHand.random(N, 1011), through the firmware in the
unix port and the emulated DAQ and skin, as the demo does) with the demo's model, then
encodes the same grasps offline from their clean streams (the training sets' encoder, the
host's spindle draws, DRAWS seeds) and decides them on the live trials' own windows and
contacts. Prints the accuracy and the median time from contact to a stable right decision
of each, and the spike totals per input group (the spindles' Ia and II apart), live against
offline.

    python docs/evaluation/snn-recipe/live_vs_offline.py neurohand-demo/model.pt 42 3
"""

import io
import sys

import numpy as np
import torch

from hil_sim.live_hand import SimulatedHand
from hil_sim.live_run import SimulatedHandLink
from neurohand.cli.run import Printer, run_live, sim_truth
from neurohand.dataset.spikes import bin_spikes
from neurohand.encoders.trial import input_neurons, trial_spikes
from neurohand.live.timeline import time_to_stable, timeline
from neurohand.training import modelfile

LIVE_SEED = 1011  # the demo's: SimulatedHand.random(trials, seed + 1000), seed 11


def offline_counts(trial, draw_seed, start_s, window_start_s, n, names, rows, bin_ms):
    """The trial's offline encoding (started at start_s on the session clock) binned as the
    live trial's n bins from its window's start."""
    neuron, t = trial_spikes(trial, seed=draw_seed)
    w = bin_ms / 1000.0
    t = t + start_s - np.floor(window_start_s / w) * w
    row = np.array([rows.get(names[k], -1) for k in neuron])
    keep = (row >= 0) & (t >= 0) & (t < n * w)
    return bin_spikes(row[keep], t[keep], len(rows), n, bin_ms).astype(np.float32)


def load_model(model_path):
    """(model, classifier, bin_ms, input names, their groups, the model's row of each input
    channel), torch on one thread as live."""
    torch.set_num_threads(1)
    model, classifier = modelfile.load(model_path)
    names, groups = input_neurons()
    rows = {c: k for k, c in enumerate(model["inputs"]["channels"])}
    return model, classifier, float(model["inputs"]["bin_ms"]), names, groups, rows


def play_live(model, classifier, trials):
    """The demo's live grasps played with the model: (hand, runner, shift), with hand time +
    shift = the session clock."""
    hand = SimulatedHand.random(trials, LIVE_SEED)
    with SimulatedHandLink(hand, seed=11) as link:
        printer = Printer(False, truth=sim_truth(hand, link, model), out=io.StringIO())
        runner, _ = run_live(model, classifier, link.ports, hand.duration_s + 2.0, printer)
        return hand, runner, link.origin_s - runner.t0


def scheduled_index(hand, shift, live):
    """The index of the hand's trial that a live trial's window belongs to."""
    return min(range(len(hand.schedule)), key=lambda j: abs(
        hand.schedule[j].start_s + shift - live["window_start_s"]))  # fmt: skip


def main(model_path, trials, draws):
    model, classifier, bin_ms, names, groups, rows = load_model(model_path)
    classes, channels = model["classes"], model["inputs"]["channels"]
    # the spindles' two afferents apart ("stretch<i>.Ia", "stretch<i>.II")
    group_of = np.array([groups[names.index(c)] if groups[names.index(c)] != "proprio"
                         else "proprio " + c.rsplit(".", 1)[1] for c in channels])  # fmt: skip
    hand, runner, shift = play_live(model, classifier, trials)
    results = {"live": []}
    totals = {g: [0.0, 0.0] for g in sorted(set(group_of))}
    for k, (live, fed) in enumerate(zip(runner.trials, runner.trial_inputs)):
        scheduled = scheduled_index(hand, shift, live)
        trial = hand.trials[scheduled]
        true = classes.index(trial.labels["object"])

        def judge(x, live=live, true=true):
            line = timeline(classifier, x, live["window_start_s"], bin_ms)
            return line.decision[-1] == true, time_to_stable(line, true, live["contact_s"])

        results["live"].append(judge(fed.astype(np.float32)))
        for d in range(draws):
            start = hand.schedule[scheduled].start_s + shift
            x = offline_counts(trial, 100 * (d + 1) + k, start, live["window_start_s"],
                               fed.shape[1], names, rows, bin_ms)  # fmt: skip
            results.setdefault("offline, draws %d" % d, []).append(judge(x))
            if d == 0:
                for g in totals:
                    totals[g][0] += fed[group_of == g].sum()
                    totals[g][1] += x[group_of == g].sum()
    for name, judged in results.items():
        stable = [s for _, s in judged if s is not None]
        print("%-18s right %d of %d, median time to stable %.2f s"
              % (name, sum(r for r, _ in judged), len(judged), np.median(stable)))  # fmt: skip
    for g, (live_n, offline_n) in totals.items():
        ratio = live_n / max(offline_n, 1)
        print("%-12s spikes live %d, offline %d (%.3f)" % (g, live_n, offline_n, ratio))


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
