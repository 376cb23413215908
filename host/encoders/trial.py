"""A recorded trial -> the spikes of every input neuron of the classifier.

The input neurons of the paper's network, in this order (INPUT_GROUPS names the groups of the
ablation, Table II):

    fingertip    24  SA + RA of each fingertip force channel          (host encoders)
    skin-force   42  SA + RA of each skin cell's 3 force channels     (host encoders)
    skin-accel   21  RA of each skin cell's 3 acceleration channels   (host encoders)
    skin-temp    14  thermoreceptor of each cell's 2 temperatures     (host encoders)
    proprio      10  Ia + II spindle afferents of the 5 stretch sensors (the firmware's encoder,
                     run on the host: spindle.py)

The object and pose tasks leave the temperatures out, as the paper does ("all" below: 97
neurons); the material task uses them on its own (material.py). A trial without a stream
gives no spikes for its neurons (a hand without skin still trains on its fingertips). The
sensor sets of that choice are layout.SENSOR_SETS; the spikes are binned as
dataset/spikes.py says (bin_spikes).
"""

import numpy as np

from ..dataset.trial import DatasetError
from ..layout import ACCELERATION, FORCE, SKIN_STREAM_CHANNELS, TEMPERATURE, Layout
from .hand import encode_trial
from .spindle import encode_stretch

STRETCH_SENSORS = 5  # the hand's Bend Labs sensors; spindle neurons 2 i (Ia), 2 i + 1 (II)

INPUT_GROUPS = ("fingertip", "skin-force", "skin-accel", "skin-temp", "proprio")


THIS_HAND_STREAMS = ("fingertip", "fingertip_counts", "skin", "stretch")


def is_this_hand(described):
    """Whether a manifest's streams are the paper's hand's (hil_sim, record): the streams
    this module encodes, with its channels. Any other layout is encoded by kind
    (by_kind.py)."""
    if not described or not set(described) <= set(THIS_HAND_STREAMS):
        return False
    layout = Layout()
    tips = [layout.channels[i].name for i in layout.group_channels("fingertip")]
    expected = {"fingertip": tips, "fingertip_counts": tips, "skin": list(SKIN_STREAM_CHANNELS)}
    for name, d in described.items():
        channels = list(d.get("channels", []))
        if name == "stretch":
            if not all(c.endswith(LENGTH_COLUMNS + (".angle",)) for c in channels):
                return False
        elif channels != expected[name]:
            return False
    return True


def _host_group(layout, neuron):
    channel = layout.channels[neuron.channel]
    if channel.group == "fingertip":
        return "fingertip"
    return {FORCE: "skin-force", ACCELERATION: "skin-accel", TEMPERATURE: "skin-temp"}[
        channel.quantity
    ]


def input_neurons(layout=None, stretch_sensors=STRETCH_SENSORS):
    """(names, groups): the input neurons in encode order, with each one's INPUT_GROUPS name."""
    layout = layout if layout is not None else Layout()
    names = layout.neuron_names()
    groups = [_host_group(layout, n) for n in layout.neurons]
    for i in range(stretch_sensors):
        names += ["stretch%d.Ia" % i, "stretch%d.II" % i]
        groups += ["proprio", "proprio"]
    return names, groups


def hand_streams(trial, layout):
    """The trial's samples as the hand encoder's sources: "fingertip" and "cellN"."""
    out = {}
    if "fingertip" in trial.streams:
        tip = trial.streams["fingertip"]
        out["fingertip"] = (tip.t, tip.values)
    skin = trial.streams.get("skin")
    if skin is not None and skin.source is not None:
        for cell in layout.skin_cell_ids:
            rows = skin.source == cell
            if rows.any():
                out["cell%d" % cell] = (skin.t[rows], skin.values[rows])
    return out


SIMULATED_STRETCH_MM = (0.0, 13.0)  # rest and full stretch of the simulated hand's sensors


def calibration_problem(pair):
    """What is wrong with a finger's calibration [rest, full] (None: nothing)."""
    pair_ok = isinstance(pair, (list, tuple)) and len(pair) == 2
    if not pair_ok or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in pair
    ):
        return "must be [rest, full], got %r" % (pair,)
    if pair[0] == pair[1]:
        return "has rest == full (%r)" % (pair[0],)
    return None


def stretch_calibration(meta, fingers):
    """(rest, full) arrays, one entry per finger, from a trial's meta "stretch_calibration_mm":
    [rest, full] for every finger, or {finger: [rest, full]} (`neurohand record
    --stretch-calibration` writes this from the board's calibration.json), in the stretch
    stream's units; absent: the simulated hand's 0-13 mm. DatasetError where it is malformed,
    lacks a finger, or has rest == full."""
    given = meta.get("stretch_calibration_mm", SIMULATED_STRETCH_MM)
    pairs = [given.get(f) for f in fingers] if isinstance(given, dict) else [given] * len(fingers)
    for finger, pair in zip(fingers, pairs):
        problem = "is missing" if pair is None else calibration_problem(pair)
        if problem:
            raise DatasetError("the trial's stretch_calibration_mm of %r %s" % (finger, problem))
    return tuple(np.array([float(p[i]) for p in pairs]) for i in (0, 1))


LENGTH_COLUMNS = (".stretch", ".volt")  # a Bend Labs sensor's stretch (mm), a cord's volts


def stretch_lengths(trial):
    """Normalised lengths L = (x - rest) / (full - rest), (n, fingers), of the stretch
    stream's length columns ("<finger>.stretch", or "<finger>.volt" for a resistive cord),
    with the trial's calibration (stretch_calibration)."""
    stretch = trial.streams["stretch"]
    columns = [i for i, c in enumerate(stretch.channels) if c.endswith(LENGTH_COLUMNS)]
    fingers = [stretch.channels[i].rsplit(".", 1)[0] for i in columns]
    rest, full = stretch_calibration(trial.meta, fingers)
    return stretch.t, (stretch.values[:, columns] - rest) / (full - rest)


def trial_spikes(trial, layout=None, seed=0):
    """(neuron, time_s) of every input neuron (input_neurons order) over the trial."""
    layout = layout if layout is not None else Layout()
    spikes = encode_trial(hand_streams(trial, layout), trial.duration_s, layout)
    neuron, time_s = [spikes.neuron.astype(np.int64)], [spikes.time_s]
    if "stretch" in trial.streams:
        t, lengths = stretch_lengths(trial)
        ids, times = encode_stretch(t, lengths, seed=seed)
        neuron.append(layout.n_neurons + ids.astype(np.int64))
        time_s.append(times)
    return np.concatenate(neuron), np.concatenate(time_s)
