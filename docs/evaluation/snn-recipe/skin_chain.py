"""Issue 15's live delay, the skin's share: plays the demo's live grasps (as live_vs_offline.py
does) and decides the same grasps offline on the live trials' windows, their skin streams
given four ways: as the dataset holds them (the cells' send-on-delta samples, in physical
units); re-sampled and quantised as the emulated cells did live until they replayed the
trials' packets (the held trial samples read on a 250 Hz clock of another phase, rounded to
the packet's counts, sent on delta again in counts); quantised only; re-sampled only. Prints
the accuracy and the median time from contact to a stable right decision of each, and the
skin acceleration neurons' spike totals. (Since the simulated skin is in counts, grasp-2,
"quantised only" is the dataset's stream itself.)

    python docs/evaluation/snn-recipe/skin_chain.py neurohand-demo/model.pt 42
"""

import copy
import dataclasses
import sys
from pathlib import Path

import numpy as np

from hil_sim.send_on_delta import SendOnDelta
from hil_sim.skin import (
    HEARTBEAT_S,
    HEARTBEAT_SLACK_S,
    Thresholds,
    cell_rule,
    from_counts,
    to_counts,
)
from neurohand.layout import SKIN_RATE_HZ
from neurohand.live.timeline import time_to_stable, timeline

sys.path.insert(0, str(Path(__file__).parent))
from live_vs_offline import (  # noqa: E402
    load_model,
    offline_counts,
    play_live,
    scheduled_index,
)


def as_emulated(trial, rng, resample=True, quantise=True):
    """The trial with its skin stream through (part of) the emulated cells' chain."""
    skin = trial.streams["skin"]
    times, values, sources = [], [], []
    for cell in sorted(set(skin.source.tolist())):
        own = np.flatnonzero(skin.source == cell)
        t, v = skin.t[own], skin.values[own].astype(np.float64)
        if resample:  # the held samples, read on the cell's own clock
            clock = (
                rng.uniform(0, 1 / SKIN_RATE_HZ)
                + np.arange(int(trial.duration_s * SKIN_RATE_HZ)) / SKIN_RATE_HZ
            )
            t, v = clock, v[np.maximum(0, np.searchsorted(t, clock, side="right") - 1)]
        if quantise:
            counts = to_counts(v)
            keep = cell_rule().indices(t, counts)
            v = from_counts(counts)
        else:
            th = Thresholds()
            limits = np.repeat((th.force_n, th.accel_g, th.temp_c), (3, 3, 2))
            keep = SendOnDelta(limits, HEARTBEAT_S, HEARTBEAT_SLACK_S).indices(t, v)
        times.append(t[keep])
        values.append(v[keep])
        sources.append(np.full(len(keep), cell))
    order = np.argsort(np.concatenate(times), kind="stable")
    new = copy.copy(trial)
    new.streams = dict(trial.streams)
    new.streams["skin"] = dataclasses.replace(
        skin, t=np.concatenate(times)[order], source=np.concatenate(sources)[order],
        values=np.concatenate(values)[order].astype(np.float32),
    )  # fmt: skip
    return new


def main(model_path, trials):
    model, classifier, bin_ms, names, groups, rows = load_model(model_path)
    classes, channels = model["classes"], model["inputs"]["channels"]
    accel = np.array([groups[names.index(c)] == "skin-accel" for c in channels])
    hand, runner, shift = play_live(model, classifier, trials)
    rng = np.random.default_rng(5)
    ways = {
        "offline": {},
        "skin re-sampled and quantised (as live)": {},
        "skin quantised only": {"resample": False},
        "skin re-sampled only": {"quantise": False},
    }
    judged = {"live": [], **{name: [] for name in ways}}
    accel_spikes = dict.fromkeys(judged, 0.0)
    for k, (live, fed) in enumerate(zip(runner.trials, runner.trial_inputs)):
        j = scheduled_index(hand, shift, live)
        trial, start = hand.trials[j], hand.schedule[j].start_s + shift
        true = classes.index(trial.labels["object"])
        inputs = {"live": fed}
        for name, kw in ways.items():
            given = trial if name == "offline" else as_emulated(trial, rng, **kw)
            inputs[name] = offline_counts(given, 100 + k, start, live["window_start_s"],
                                          fed.shape[1], names, rows, bin_ms)  # fmt: skip
        for name, x in inputs.items():
            line = timeline(classifier, x.astype(np.float32), live["window_start_s"], bin_ms)
            judged[name].append((line.decision[-1] == true,
                                 time_to_stable(line, true, live["contact_s"])))  # fmt: skip
            accel_spikes[name] += x[accel].sum()
    for name, results in judged.items():
        stable = [s for _, s in results if s is not None]
        print("%-40s right %d of %d, median time to stable %.2f s, skin-accel spikes %d"
              % (name, sum(r for r, _ in results), len(results), np.median(stable),
                 accel_spikes[name]))  # fmt: skip


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], int(sys.argv[2]))
