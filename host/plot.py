"""The paper's signal figure for one trial: fingertip force, stretch, skin force and
acceleration, and the spike raster of the encoded trial (matplotlib, written to a file)."""

import matplotlib

matplotlib.use("Agg")  # files only: no display needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .atomicfile import writing
from .encoders.hand import encode_trial  # noqa: E402
from .encoders.spindle import encode_stretch  # noqa: E402
from .encoders.trial import hand_streams, stretch_lengths  # noqa: E402
from .layout import Layout  # noqa: E402

FINGERTIP_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple")


def _fingertip_panel(ax, trial, layout):
    tip = trial.streams["fingertip"]
    for k, finger in enumerate(layout.fingertips):
        force = np.linalg.norm(tip.values[:, 3 * k : 3 * k + 3], axis=1)
        ax.plot(tip.t, force, color=FINGERTIP_COLOURS[k], lw=0.8, label=finger)
    ax.set_ylabel("fingertip |F| (N)")


def _stretch_panel(ax, trial, layout):
    stretch = trial.streams["stretch"]
    for k, c in enumerate(c for c in stretch.channels if c.endswith(".stretch")):
        col = stretch.channels.index(c)
        ax.plot(stretch.t, stretch.values[:, col], color=FINGERTIP_COLOURS[k], lw=0.8,
                label=c.split(".")[0])  # fmt: skip
    ax.set_ylabel("stretch (mm)")


def _skin_panel(columns, label, first_cell_only=False):
    def panel(ax, trial, layout):
        skin = trial.streams["skin"]
        cells = np.unique(skin.source)
        for cell in cells[:1] if first_cell_only else cells:
            rows = skin.source == cell
            if first_cell_only:
                for j, axis in zip(columns, "xyz"):
                    ax.step(skin.t[rows], skin.values[rows, j], where="post", lw=0.8,
                            label="cell %d %s" % (cell, axis))  # fmt: skip
            else:
                value = skin.values[rows][:, columns].mean(axis=1)
                ax.step(skin.t[rows], value, where="post", lw=0.8, label="cell %d" % cell)
        ax.set_ylabel(label)

    return panel


def _panels(trial):
    """The panels this trial has data for, in the paper's order."""
    panels = []
    if "fingertip" in trial.streams:
        panels.append(_fingertip_panel)
    if "stretch" in trial.streams:
        panels.append(_stretch_panel)
    skin = trial.streams.get("skin")
    if skin is not None and skin.source is not None and len(skin.t):
        panels.append(_skin_panel([0, 1, 2], "skin force (N, mean of 3)"))
        panels.append(_skin_panel([3, 4, 5], "skin acc. (g)", first_cell_only=True))
        panels.append(_skin_panel([6, 7], "skin temp. (C)"))
    return panels


def plot_trial(trial, out_path, title=None):
    layout = Layout()
    panels = _panels(trial)
    fig, axes = plt.subplots(len(panels) + 1, 1, figsize=(10, 2.2 * len(panels) + 4),
                             sharex=True,
                             gridspec_kw={"height_ratios": [1] * len(panels) + [2]})  # fmt: skip
    for ax, panel in zip(axes, panels):
        panel(ax, trial, layout)
        ax.legend(loc="upper right", fontsize=6, ncol=7)
    raster = axes[-1]
    spikes = encode_trial(hand_streams(trial, layout), trial.duration_s, layout)
    raster.scatter(spikes.time_s, spikes.neuron, s=0.5, c="k", marker="|")
    n_host = layout.n_neurons
    if "stretch" in trial.streams:
        t, lengths = stretch_lengths(trial)
        neuron, time_s = encode_stretch(t, lengths, seed=0)
        raster.scatter(time_s, n_host + neuron, s=0.5, c="tab:brown", marker="|")
    raster.set_ylabel("neuron (host 0-%d, spindle above)" % (n_host - 1))
    raster.set_xlabel("time (s)")
    fig.suptitle(title or ", ".join("%s %s" % kv for kv in trial.labels.items() if kv[1]))
    fig.tight_layout()
    with writing(out_path):
        fig.savefig(out_path, dpi=120)
    plt.close(fig)
