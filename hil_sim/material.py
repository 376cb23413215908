"""The paper's material experiment, simulated: the palm pressed on wood, iron, PVC and LDPE
samples lying on a hot plate at 50 C; per trial 30 s of the palm's skin cells from the moment
a cell's force crosses a small threshold (the paper's section "Material Classification
Task"). The heat transfer is hil_sim.thermal (its docstring: model, materials, sources).

A trial, all draws from the trial's seed:
    plate    50 C +- 0.5 (sd) at the surface, cycling by up to 0.3 C over 20-60 s (the
             controller); the sample in steady state between plate and air (h_top 10-16),
             its top below the plate by what its k and thickness let through (at 24 C
             air: iron 0.9 C, LDPE 5 C, oak and PVC 8 C)
    air      22-26 C, drifting by up to 0.3 C over 2-10 min
    cells    all seven start at one temperature of 28-34 C (+- 0.3 C each), held above the
             air by their electronics; those the press does not reach see only the air
    press    the palm meets the sample tilted (a random direction): 4-7 of the 7 cells
             touch, those deeper in pressing harder, 10-25 N in all (a few N per cell);
             each cell's force rises over 0.3-1 s (smoothstep), later by up to 0.15 s for
             the cells barely touching, relaxes by 2-10 % (the cover creeping, 2-8 s) and
             trembles by 0.5-2 % (the arm, 0.5-4 Hz); the three force sensors of a cell
             share its force unevenly (+- 15 %). Pressure = force / cell area (a hexagon
             15 mm across: 1.95 cm2), contact conductance from it (thermal.contact_conductance,
             h_ref drawn 2100-4200 W/(m2 K) per trial: the estimate's uncertainty)
    motion   the arm's approach (5-15 mm/s) stopping over the ramp: a half-sine deceleration
             on z, at most 0.01 g; readings are offset-free (gravity removed)

The hand (fixed for a dataset, from its seed): each temperature sensor's lag (0.5-0.9 s)
and offset (sd 0.15 C). Noise per sample: force 5 mN, acceleration 4 mg, temperature
0.02 C (sd), then the adapter's counts (neurohand.sensors.skin: 1 mN, 1/1024 g, 0.01 C).

Send-on-delta (hil_sim.skin's Thresholds and heartbeat): every cell samples at 250 Hz on its
own clock phase and sends a packet when a count changed by more than force 0.02 N,
acceleration 0.05 g or temperature 0.1 C since its last packet, and at least every 100 ms.
The recording starts at the first packet whose force on any sensor exceeds 0.05 N
(t = 0, the trigger) and keeps every packet up to 30 s after it.

Dataset: stream "skin" (event driven, rate 250 Hz), one row per packet: t (s since the
trigger), values (n, 8) = 3 forces N, 3 accelerations g, 2 temperatures C, source = cell
id; labels {"material": name}; meta: source, seed, generator version, every physical
parameter drawn. Trials in material order (wood, iron, PVC, LDPE), --trials of each.
"""

import argparse
import math

import numpy as np

from neurohand.dataset import Stream, Trial
from neurohand.dataset.kinds import SKIN_KINDS
from neurohand.dataset.labels import MATERIALS
from neurohand.layout import SKIN_CELL_IDS, SKIN_RATE_HZ
from neurohand.sensors.skin import (
    ACCEL_G_PER_COUNT,
    DEFAULT_FORCE_COUNTS_PER_N,
    TEMP_C_PER_COUNT,
)

from . import thermal
from .generate import generate
from .send_on_delta import SendOnDelta
from .skin import HEARTBEAT_S, Thresholds, thresholds_in_counts

HELP = "the palm pressed on wood, iron, PVC and LDPE samples on a 50 C hot plate"
SOURCE = "hil_sim.material"
GENERATOR_VERSION = 1
DURATION_S = 30.0
TRIGGER_N = 0.05
THRESHOLDS = Thresholds()
PERIOD_S = 1.0 / SKIN_RATE_HZ
HEARTBEAT_TICKS = int(round(HEARTBEAT_S / PERIOD_S))
PRE_ROLL_S = 0.2  # simulated before the first touch
CELL_AREA_M2 = math.sqrt(3) / 2 * 0.015**2
PITCH_MM = 15.0
N_CELLS = len(SKIN_CELL_IDS)
FORCE_NOISE_N = 0.005
ACCEL_NOISE_G = 0.004
TEMP_NOISE_C = 0.02

CHANNELS = ["force0", "force1", "force2", "acc0", "acc1", "acc2", "temp0", "temp1"]
UNITS = ["N"] * 3 + ["g"] * 3 + ["C"] * 2
_DELTA = thresholds_in_counts(THRESHOLDS, DEFAULT_FORCE_COUNTS_PER_N)
_RULE = SendOnDelta(_DELTA, HEARTBEAT_TICKS)  # on the cell's sample ticks


def cell_positions_mm(n=N_CELLS):
    """The palm's cells (an assumption: the paper shows no layout): the first in the centre,
    the others around it on a hexagonal ring, PITCH_MM apart."""
    angles = np.arange(n - 1) * 2 * math.pi / max(n - 1, 1)
    ring = PITCH_MM * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return np.vstack([[0.0, 0.0], ring])


def skin_stream(t=None, values=None, source=None):
    return Stream(
        t=np.zeros(0) if t is None else t,
        values=np.zeros((0, len(CHANNELS))) if values is None else values,
        channels=CHANNELS, units=UNITS, rate_hz=SKIN_RATE_HZ, event_driven=True,
        source=np.zeros(0, dtype=np.int32) if source is None else source,
        sources=list(SKIN_CELL_IDS), kinds=list(SKIN_KINDS),
    )  # fmt: skip


def hand_parameters(seed, n_cells=N_CELLS):
    """What stays the same over a dataset: each temperature sensor's lag and offset."""
    rng = np.random.default_rng([seed, 0])
    return {
        "temp_lag_s": rng.uniform(0.5, 0.9, (n_cells, 2)).round(4).tolist(),
        "temp_offset_c": rng.normal(0.0, 0.15, (n_cells, 2)).round(4).tolist(),
    }


def trial_specs(seed, trials_per_material):
    hand = hand_parameters(seed)
    return [
        {"material": m, "seed": seed, "index": i * trials_per_material + j, "hand": hand}
        for i, m in enumerate(MATERIALS)
        for j in range(trials_per_material)
    ]


def draw_conditions(rng, n_cells=N_CELLS):
    """Everything one trial draws (the module docstring), as plain numbers for the meta."""
    pos = cell_positions_mm(n_cells)
    n_contact = int(rng.integers(4, n_cells + 1))
    phi = rng.uniform(0, 2 * math.pi)
    height = pos @ np.array([math.cos(phi), math.sin(phi)])
    order = np.argsort(height, kind="stable")
    if n_contact < n_cells:
        lo, hi = height[order[n_contact - 1]], height[order[n_contact]]
        level = lo + rng.uniform(0.3, 0.9) * (hi - lo)
    else:
        level = height.max() + rng.uniform(0.3, 1.0) * PITCH_MM
    depth = np.zeros(n_cells)  # how far into the sample each cell would reach, plus the
    depth[order[:n_contact]] = level - height[order[:n_contact]] + 0.5 * PITCH_MM  # cover
    total = rng.uniform(10.0, 25.0)
    force = total * depth / depth.sum()
    spread = rng.uniform(0.02, 0.15)
    delay = np.where(force > 0, (1 - depth / depth.max()) * spread, 0.0)
    shares = np.clip(1 / 3 * (1 + 0.15 * rng.standard_normal((n_cells, 3))), 0.1, None)
    shares /= shares.sum(axis=1, keepdims=True)
    t_cell = rng.uniform(28.0, 34.0)
    return {
        "contact_cells": [SKIN_CELL_IDS[i] for i in sorted(order[:n_contact])],
        "press_direction_rad": phi,
        "total_force_n": total,
        "cell_force_n": force.tolist(),
        "touch_delay_s": delay.tolist(),
        "force_share": shares.tolist(),
        "ramp_s": rng.uniform(0.3, 1.0),
        "creep_fraction": rng.uniform(0.02, 0.10),
        "creep_tau_s": rng.uniform(2.0, 8.0),
        "tremor_fraction": rng.uniform(0.005, 0.02),
        "tremor_hz": rng.uniform(0.5, 4.0, 3).tolist(),
        "tremor_phase_rad": rng.uniform(0, 2 * math.pi, 3).tolist(),
        "approach_mm_per_s": rng.uniform(5.0, 15.0),
        "t_amb_c": rng.uniform(22.0, 26.0),
        "amb_drift_c": rng.uniform(0.0, 0.3),
        "amb_period_s": rng.uniform(120.0, 600.0),
        "amb_phase_rad": rng.uniform(0, 2 * math.pi),
        "t_plate_c": 50.0 + 0.5 * rng.standard_normal(),
        "plate_cycle_c": rng.uniform(0.0, 0.3),
        "plate_period_s": rng.uniform(20.0, 60.0),
        "plate_phase_rad": rng.uniform(0, 2 * math.pi),
        "h_top": thermal.H_TOP * rng.uniform(0.8, 1.2),
        "h_air": thermal.H_AIR * rng.uniform(0.8, 1.2),
        "h_plate": rng.uniform(200.0, 600.0),
        "h_ref": thermal.H_REF * rng.uniform(0.7, 1.4),
        "t_cell_c": (t_cell + 0.3 * rng.standard_normal(n_cells)).tolist(),
        "clock_phase_s": rng.uniform(0, PERIOD_S, n_cells).tolist(),
    }


def cell_forces(c, t):
    """Each cell's normal force (N) at times t (s since the first touch): (len(t), cells)."""
    t = np.asarray(t, dtype=np.float64)[:, None]
    since = t - np.asarray(c["touch_delay_s"])[None, :]
    s = np.clip(since / c["ramp_s"], 0.0, 1.0)
    relax = 1 - c["creep_fraction"] * (1 - np.exp(-np.maximum(since, 0) / c["creep_tau_s"]))
    wave = sum(
        np.sin(2 * math.pi * f * t + p) for f, p in zip(c["tremor_hz"], c["tremor_phase_rad"])
    )
    tremor = 1 + c["tremor_fraction"] * math.sqrt(2 / 3) * wave
    return np.asarray(c["cell_force_n"])[None, :] * s * s * (3 - 2 * s) * relax * tremor


def ambient(c, t):
    return c["t_amb_c"] + c["amb_drift_c"] * np.sin(
        2 * math.pi * t / c["amb_period_s"] + c["amb_phase_rad"]
    )


def plate(c, t):
    return c["t_plate_c"] + c["plate_cycle_c"] * np.sin(
        2 * math.pi * t / c["plate_period_s"] + c["plate_phase_rad"]
    )


def send_on_delta(counts):
    """Indices of the ticks a cell sends at, given its counts (ticks, 8): send_on_delta.py's
    rule on the sample ticks, at the latest HEARTBEAT_TICKS after the last packet."""
    return _RULE.indices(np.arange(len(counts)), counts)


def make_trial(spec):
    """One trial of spec {"material", "seed", "index", "hand"} (module docstring)."""
    rng = np.random.default_rng([spec["seed"], 1, spec["index"]])
    c = draw_conditions(rng)
    material = thermal.SAMPLE_MATERIALS[spec["material"]]
    n_cells = N_CELLS
    # every cell's 250 Hz clock, the forces (they decide when the recording starts)
    horizon = PRE_ROLL_S + 1.5 + DURATION_S + 0.5
    ticks = (
        -PRE_ROLL_S
        + np.asarray(c["clock_phase_s"])[None, :]
        + PERIOD_S * np.arange(int(horizon / PERIOD_S))[:, None]
    )  # (ticks, cells)
    force = np.stack([cell_forces(c, ticks[:, i])[:, i] for i in range(n_cells)], axis=1)
    share = np.asarray(c["force_share"])
    sensed = force[:, :, None] * share[None] + FORCE_NOISE_N * rng.standard_normal(
        force.shape + (3,)
    )
    f_counts = np.clip(np.rint(sensed * DEFAULT_FORCE_COUNTS_PER_N), 0, 0xFFFF).astype(np.int64)
    above = np.nonzero((f_counts > TRIGGER_N * DEFAULT_FORCE_COUNTS_PER_N).any(axis=(1, 2)))[0]
    t_end = ticks[above[0]].max() + DURATION_S + 2 * HEARTBEAT_S
    # heat: the column under every cell, stepped on a grid that divides the clock period
    column = thermal.Column([thermal.Layer(material, thermal.SAMPLE_THICKNESS_M)])
    p_max = float(np.max(c["cell_force_n"])) * 1.1 / CELL_AREA_M2
    h_max = float(thermal.contact_conductance(p_max, h_ref=c["h_ref"]))
    limit = column.stable_dt(h_max, c["h_plate"], c["h_top"], c["h_air"])
    dt = PERIOD_S / math.ceil(PERIOD_S / (0.9 * limit))
    steps = int(math.ceil((t_end + PRE_ROLL_S) / dt))
    t_steps = -PRE_ROLL_S + dt * np.arange(steps + 1)
    mid = t_steps[:-1] + dt / 2
    h_c = thermal.contact_conductance(cell_forces(c, mid) / CELL_AREA_M2, h_ref=c["h_ref"])
    t_amb0, t_plate0 = float(ambient(c, t_steps[0])), float(plate(c, t_steps[0]))
    temps, q = column.steady_state(
        t_plate0, t_amb0, c["t_cell_c"], c["h_plate"], c["h_top"], c["h_air"]
    )
    faces, _ = column.simulate(
        temps, q, dt, h_c, ambient(c, mid), plate(c, mid), c["h_plate"], c["h_top"], c["h_air"]
    )
    hand = spec["hand"]
    reading = thermal.first_order_lag(faces[:, :, 0], dt, np.asarray(hand["temp_lag_s"]))
    # the samples each cell takes, as the adapter's counts, then what it sends
    rows_t, rows_v, rows_src = [], [], []
    ramp = c["ramp_s"]
    for i, cell in enumerate(SKIN_CELL_IDS):
        tk = ticks[:, i][ticks[:, i] <= t_steps[-1]]
        temp = np.stack([np.interp(tk, t_steps, reading[:, i, m]) for m in range(2)], axis=1)
        temp += np.asarray(hand["temp_offset_c"][i]) + TEMP_NOISE_C * rng.standard_normal(
            temp.shape
        )
        acc = ACCEL_NOISE_G * rng.standard_normal((len(tk), 3))
        stopping = (tk >= 0) & (tk <= ramp)
        acc[:, 2] += (
            np.where(
                stopping,
                c["approach_mm_per_s"] * 1e-3 / ramp * math.pi / 2 * np.sin(math.pi * tk / ramp),
                0.0,
            )
            / 9.80665
        )
        counts = np.concatenate(
            [
                f_counts[: len(tk), i],
                np.clip(np.rint(acc / ACCEL_G_PER_COUNT), -32768, 32767).astype(np.int64),
                np.clip(np.rint(temp / TEMP_C_PER_COUNT), -32768, 32767).astype(np.int64),
            ],
            axis=1,
        )
        sent = send_on_delta(counts)
        rows_t.append(tk[sent])
        rows_v.append(counts[sent])
        rows_src.append(np.full(len(sent), cell, dtype=np.int32))
    t = np.concatenate(rows_t)
    counts = np.concatenate(rows_v)
    src = np.concatenate(rows_src)
    trigger = float(t[(counts[:, :3] > TRIGGER_N * DEFAULT_FORCE_COUNTS_PER_N).any(axis=1)].min())
    keep = (t >= trigger) & (t <= trigger + DURATION_S + 1e-9)
    order = np.lexsort((src[keep], t[keep]))
    t, counts, src = t[keep][order] - trigger, counts[keep][order], src[keep][order]
    values = np.concatenate(
        [
            counts[:, :3] / DEFAULT_FORCE_COUNTS_PER_N,
            counts[:, 3:6] * ACCEL_G_PER_COUNT,
            counts[:, 6:] * TEMP_C_PER_COUNT,
        ],
        axis=1,
    )
    surface = temps[:, column.face]
    contact_c = thermal.contact_temperature(
        material.effusivity, temps[:, column.top], thermal.CELL_LAYERS[0].material.effusivity,
        surface,
    )  # fmt: skip
    meta = {
        "source": SOURCE,
        "generator_version": GENERATOR_VERSION,
        "seed": spec["seed"],
        "trial_index": spec["index"],
        "material": material.describe(),
        "sample_thickness_mm": thermal.SAMPLE_THICKNESS_M * 1e3,
        "sample_top_c": float(temps[0, column.top]),
        "cell_layers": [layer.describe() for layer in thermal.CELL_LAYERS],
        "cell_heat_w_per_m2": q.tolist(),
        "contact_temperature_c": contact_c.tolist(),
        "conditions": c,
        "hand": hand,
        "trigger_after_touch_s": trigger,
        "cell_area_m2": CELL_AREA_M2,
        "contact_model": {
            "h_ref": c["h_ref"],
            "p_ref_pa": thermal.P_REF,
            "exponent": thermal.H_EXPONENT,
        },  # fmt: skip
        "noise": {"force_n": FORCE_NOISE_N, "accel_g": ACCEL_NOISE_G, "temp_c": TEMP_NOISE_C},
        "send_on_delta": {
            "force_n": THRESHOLDS.force_n,
            "accel_g": THRESHOLDS.accel_g,
            "temp_c": THRESHOLDS.temp_c,
            "heartbeat_s": HEARTBEAT_S,
        },  # fmt: skip
        "trigger_n": TRIGGER_N,
        "duration_s": DURATION_S,
        "time_step_s": dt,
        "grid_nodes": column.n_nodes,
    }
    return Trial(
        labels={"material": spec["material"]},
        streams={"skin": skin_stream(t, values, src)},
        meta=meta,
    )


def _positive(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return value


def add_arguments(parser):
    parser.add_argument(
        "--trials", type=_positive, default=10, help="trials per material (10, as the paper)"
    )


def simulate(args):
    """Write the dataset to args.out (trials per material args.trials, args.seed, workers
    args.workers, progress bar unless args.no_progress); returns its manifest."""
    specs = trial_specs(args.seed, args.trials)
    generator = {
        "source": SOURCE,
        "version": GENERATOR_VERSION,
        "seed": args.seed,
        "trials_per_material": args.trials,
        "materials": {m: thermal.SAMPLE_MATERIALS[m].describe() for m in MATERIALS},
        "sample_thickness_mm": thermal.SAMPLE_THICKNESS_M * 1e3,
        "cell_layers": [layer.describe() for layer in thermal.CELL_LAYERS],
        "hand": specs[0]["hand"] if specs else hand_parameters(args.seed),
    }
    return generate(
        args.out, "material", {"material": list(MATERIALS)}, {"skin": skin_stream().describe()},
        generator, make_trial, specs, workers=args.workers,
        progress=not getattr(args, "no_progress", False),
    )  # fmt: skip
