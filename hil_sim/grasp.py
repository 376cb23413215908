"""Simulated grasps of the 14 objects in 3 poses: the paper's object and pose dataset.

Each trial: approach, grasp, lift, hold, lower, release, about 6 s. The soft hand's single
synergy s(t) (0 open .. 1 closed, minimum-jerk profiles) drives every finger towards its
full flexion; a finger stops where it meets the object's surface in that pose (objects.py:
the width it closes on), after which the motor's further command loads the contact through
the hand's compliance in series with the object's:

    F = k (theta_cmd - theta_contact) r,   1/k = 1/k_finger + 1/k_object

(k_finger 0.1 N/mm at the fingertip, the QB SoftHand's series elasticity; r = 60 mm of tip
travel per radian). Soft objects let the finger close further (F / k_object). On lift the
object's weight and inertia, m (g + a(t)), move from the table onto the fingertips as shear
shared in proportion to the normal forces; the palm, where the object reaches it, pushes
back with 0.8 of the fingers' grip, spread over the 7 skin cells by a contact patch. The
palm's accelerometers see gravity in the palm's orientation, the arm's motion (approach,
lift and lowering, minimum jerk), and damped ringing at contact and release; the skin's
thermometers see the cell's self-heating above a slowly drifting room temperature, cooled
where an object rests on it (objects.py: thermal contact factor), through a 3 s lag.

Sensors at their native rates and units, each with its own clock phase: 4 OptoForce 3-axis
(thumb, index, middle, ring) at 350 Hz in N and counts (16037 counts / 40 N, noise 3 mN,
offset drift 0.02 N/sqrt(s)); 7 skin cells at 250 Hz in the adapter packet's counts
(1 mN, 1/1024 g, 0.01 C), send-on-delta on those counts (0.02 N, 0.05 g, 0.1 C, and at least
every 100 ms), as the emulated cells send them (skin.py); 5 Bend Labs stretch sensors at
150 Hz (angle deg, noise 0.1 deg; stretch mm, 0.13 mm per degree of flexion, noise 0.02 mm).

Trial-to-trial variation: placement and yaw of the object drift as a random walk across the
30 trials of an object and pose (it is not put back after a release), timing jitter of each
phase, motor effort, sensor noise and offsets, room temperature. None of the parameters is
chosen for what a classifier makes of the data.
"""

import numpy as np

from neurohand.dataset import Stream, Trial
from neurohand.dataset.kinds import FINGERTIP_KINDS, NONE, SKIN_KINDS, STRETCH_KINDS
from neurohand.dataset.labels import OBJECTS, PAPER_LABEL_SETS, POSES, object_pose_class
from neurohand.layout import (
    AXES,
    FINGERTIP_RATE_HZ,
    FINGERTIPS,
    SKIN_CELL_IDS,
    SKIN_RATE_HZ,
    SKIN_STREAM_CHANNELS,
    SKIN_STREAM_UNITS,
)  # fmt: skip

from .generate import generate
from .objects import FINGERS, OBJECT_TABLE, pose_geometry
from .skin import Thresholds, cell_rule, from_counts, to_counts

HELP = "the paper's grasp dataset: 14 objects x 3 poses, simulated"
GENERATOR_VERSION = "grasp-2"  # 2: the skin in the adapter's counts
STRETCH_RATE_HZ = 150.0
STRETCH_MM_PER_DEG = 0.13  # Bend Labs sensor along the finger's back: 13 mm at full flexion
G = 9.81

THETA_MAX_DEG = (70.0, 100.0, 100.0, 100.0, 100.0)  # thumb, fingers: full synergy flexion
OPEN_APERTURE_MM = 110.0  # fingertip to thumb plane, hand open
K_FINGER_N_PER_MM = 0.1
TIP_MM_PER_RAD = 60.0
SENSITIVITY_COUNTS_PER_N = 16037 / 40
FORCE_NOISE_N = 0.003  # OMD-20-SE-40N noise-free resolution 2.5 mN (OnRobot datasheet)
OFFSET_DRIFT_N = 0.02  # per sqrt(s)
CELL_POSITIONS_MM = np.array(
    [[0, 0]] + [[25 * np.cos(a), 25 * np.sin(a)] for a in np.arange(6) * np.pi / 3]
)
SKIN_THRESHOLDS = Thresholds()  # the emulated cells' (skin.py)


def add_arguments(parser):
    parser.add_argument("--trials-per-pose", type=int, default=30,
                        help="grasps of each object and pose, per session (30)")  # fmt: skip
    parser.add_argument("--sessions", type=int, default=1,
                        help="placement sessions (1): each puts the objects down afresh, as "
                             "recordings made over several sittings")  # fmt: skip
    parser.add_argument("--objects", help="comma-separated subset of the 14 objects")


def session_specs(trials_per_pose, seed, sessions=1, objects=OBJECTS):
    """trial_specs of each placement session, one after the other: session 0 is
    trial_specs(trials_per_pose, seed), session s > 0 draws its placements from [seed, s]."""
    specs = []
    for s in range(sessions):
        specs += trial_specs(trials_per_pose, seed if s == 0 else [seed, s], objects)
    return specs


def _minjerk(t, t0, duration):
    """0 -> 1 between t0 and t0 + duration (minimum jerk), and its second derivative."""
    x = np.clip((t - t0) / duration, 0, 1)
    pos = 10 * x**3 - 15 * x**4 + 6 * x**5
    acc = (60 * x - 180 * x**2 + 120 * x**3) / duration**2
    acc = np.where((t > t0) & (t < t0 + duration), acc, 0.0)
    return pos, acc


def trial_specs(trials_per_pose, seed, objects=OBJECTS):
    """One spec per trial; placement and yaw drift across the trials of an object and pose."""
    rng = np.random.default_rng(seed)
    specs = []
    for obj in objects:
        for pose in POSES:
            offset, yaw = rng.normal(0, 5, 2), rng.normal(0, 8)
            for k in range(trials_per_pose):
                specs.append(
                    {"object": obj, "pose": pose, "index": k,
                     "seed": int(rng.integers(2**31)),
                     "offset_mm": [float(x) for x in offset], "yaw_deg": float(yaw)}
                )  # fmt: skip
                # the object is not put back: the next trial starts where this one left it
                offset = np.clip(offset + rng.normal(0, 3, 2), -15, 15)
                yaw = float(np.clip(yaw + rng.normal(0, 4), -25, 25))
    return specs


class _Timeline:
    def __init__(self, rng):
        j = lambda s: rng.normal(0, s)  # noqa: E731 - jitter of one phase
        self.close_start = 0.8 + j(0.08)
        self.close_s = 0.8 + j(0.06)
        self.lift_start = self.close_start + self.close_s + 0.4 + j(0.05)
        self.lift_s = 1.0 + j(0.05)
        self.lower_start = self.lift_start + self.lift_s + 1.0 + j(0.1)
        self.lower_s = 1.0 + j(0.05)
        self.release_start = self.lower_start + self.lower_s + 0.2 + j(0.03)
        self.release_s = 0.5 + j(0.03)
        self.end = self.release_start + self.release_s + 0.6
        self.effort = float(np.clip(rng.normal(0.95, 0.03), 0.85, 1.0))
        self.room_c = float(rng.uniform(22, 26))  # the lab's temperature, and its drift
        self.room_drift_c = float(rng.normal(0, 0.1))
        self.lift_m = 0.10

    def synergy(self, t):
        closing, _ = _minjerk(t, self.close_start, self.close_s)
        opening, _ = _minjerk(t, self.release_start, self.release_s)
        return self.effort * closing * (1 - opening)

    def height(self, t):
        up, a_up = _minjerk(t, self.lift_start, self.lift_s)
        down, a_down = _minjerk(t, self.lower_start, self.lower_s)
        return self.lift_m * (up - down), self.lift_m * (a_up - a_down)

    def approach_acc(self, t):
        _, acc = _minjerk(t, 0.0, self.close_start + 0.2)
        return 0.25 * acc  # 25 cm towards the object


def _finger_state(t, timeline, obj, geometry, spec, rng):
    """Per finger: actual flexion (deg) and normal force (N) at times t."""
    s = timeline.synergy(t)
    angles, forces = [], []
    yaw = np.radians(spec["yaw_deg"])
    for k in range(len(FINGERS)):
        theta_cmd = s * THETA_MAX_DEG[k]
        width = geometry.widths_mm[k]
        if width is None:
            angles.append(theta_cmd)
            forces.append(np.zeros_like(t))
            continue
        # a yawed box is wider across; placement shifts where the finger lands
        if obj.shape in ("box", "irregular"):
            other = max(obj.size_mm[0], obj.size_mm[1])
            width = width * abs(np.cos(yaw)) + min(other, width * 1.6) * abs(np.sin(yaw))
        width = width + 0.3 * spec["offset_mm"][k % 2] + rng.normal(0, 1.0)
        theta_contact = THETA_MAX_DEG[k] * np.clip(1 - width / OPEN_APERTURE_MM, 0.05, 0.95)
        push = np.radians(np.clip(theta_cmd - theta_contact, 0, None)) * TIP_MM_PER_RAD
        k_eff = 1 / (1 / K_FINGER_N_PER_MM + 1 / obj.stiffness_n_per_mm)
        force = k_eff * push
        dent_deg = np.degrees(force / obj.stiffness_n_per_mm / TIP_MM_PER_RAD)  # the object gives
        angles.append(np.minimum(theta_cmd, theta_contact + dent_deg))
        forces.append(force)
    return np.array(angles), np.array(forces)


def _fingertips(t, timeline, obj, geometry, spec, rng):
    """OptoForce forces (n, 12) N of thumb, index, middle, ring: Fx Fy Fz each."""
    _, normal = _finger_state(t, timeline, obj, geometry, spec, rng)
    normal = normal[:4]
    height, acc = timeline.height(t)
    on_table = np.clip(height / 0.005, 0, 1)  # the weight moves to the hand over 5 mm of lift
    load = obj.mass_g * 1e-3 * (G + acc) * np.maximum(on_table, height > 0)
    grip = normal.sum(axis=0)
    share = np.divide(normal, grip, out=np.zeros_like(normal), where=grip > 1e-6)
    shear = np.minimum(share * load, obj.friction * normal)
    out = np.zeros((len(t), 12))
    for k in range(4):
        out[:, 3 * k + 2] = normal[k]
        out[:, 3 * k + geometry.gravity_axis] = (-1 if k == 0 else 1) * shear[k]
        if obj.shape in ("sphere", "cylinder"):  # off-centre fingers push on a tilted normal
            out[:, 3 * k + 1 - geometry.gravity_axis] += 0.15 * (k - 2) * normal[k]
    drift = np.cumsum(rng.normal(0, OFFSET_DRIFT_N * np.sqrt(np.diff(t, prepend=t[0])[:, None]),
                                 (len(t), 12)), axis=0)  # fmt: skip
    out += drift + rng.normal(0, FORCE_NOISE_N, out.shape)
    counts = np.round(out * SENSITIVITY_COUNTS_PER_N)
    return counts / SENSITIVITY_COUNTS_PER_N, counts


def _ringing(t, t0, amplitude, freq_hz=60.0, tau_s=0.03):
    dt = t - t0
    return np.where(dt > 0, amplitude * np.exp(-dt / tau_s) * np.sin(2 * np.pi * freq_hz * dt), 0)


def _skin_samples(t, timeline, obj, geometry, spec, pose, rng, c):
    """Cell c's samples (n, 8): 3 forces N, 3 accelerations g, 2 temperatures C at times t."""
    _, normal = _finger_state(t, timeline, obj, geometry, spec, rng)
    palm_force = 0.8 * geometry.palm_contact * normal.sum(axis=0)
    centre = np.array(spec["offset_mm"])
    radius = 15 + 30 * geometry.palm_contact
    d = np.linalg.norm(CELL_POSITIONS_MM - centre, axis=1)
    weight = np.exp(-0.5 * (d / radius) ** 2) * (geometry.palm_contact > 0)
    weight = weight / weight.sum() if weight.sum() > 0 else weight
    contact_time = t[np.argmax(palm_force > 0.05)] if np.any(palm_force > 0.05) else None
    release_time = timeline.release_start
    _, lift_acc = timeline.height(t)
    gravity = np.array([0.0, -1.0, 0.0]) if pose != "top" else np.array([0.0, 0.0, -1.0])
    yaw = np.radians(spec["yaw_deg"]) * 0.1  # the hand's wrist is not quite square to it
    gravity = gravity + np.array([np.sin(yaw), 0, 0])
    room = timeline.room_c + timeline.room_drift_c * t / timeline.end
    room = room + rng.normal(0, 0.3)  # the cell's own self-heating differs a little
    lag = np.exp(-np.diff(t, prepend=t[0]) / 3.0).tolist()
    out = np.zeros((len(t), 8))
    if True:  # one cell
        share = weight[c]
        for j, dx in enumerate((-8, 0, 8)):  # three force sensors across the cell
            local = share * (1 + 0.02 * dx * (centre[0] - CELL_POSITIONS_MM[c, 0]) / radius)
            out[:, j] = np.clip(palm_force * local / 3, 0, None)
        acc = np.tile(gravity, (len(t), 1))
        acc[:, 2] += timeline.approach_acc(t) / G
        acc[:, 1 if pose != "top" else 2] += lift_acc / G
        if contact_time is not None:
            acc[:, 2] += _ringing(t, contact_time, 0.3 * geometry.palm_contact)
        acc[:, 0] += _ringing(t, release_time, 0.1 + 0.1 * geometry.palm_contact, 45.0)
        out[:, 3:6] = acc + rng.normal(0, 0.01, acc.shape)
        pressed = out[:, :3].sum(axis=1) > 0.1
        target = (2.0 * obj.thermal_contact * pressed).tolist()
        cooling = [0.0] * len(t)
        for n in range(1, len(t)):  # first-order lag of the cell's thermal mass
            cooling[n] = target[n] + (cooling[n - 1] - target[n]) * lag[n]
        for j in range(2):
            out[:, 6 + j] = room + 6.0 + 0.3 * j - np.array(cooling) + rng.normal(0, 0.02, len(t))
    out[:, 6:] = np.round(out[:, 6:], 2)
    out[:, :3] = np.clip(out[:, :3] + rng.normal(0, 0.005, out[:, :3].shape), 0, None)
    return out  # forces clipped at 0: the cells report unsigned counts


def skin_packets(times, values):
    """What a cell sends of its samples (times (n,), values (n, 8) physical): (indices of the
    samples sent, their values as the host reads them). The emulated cells' own chain
    (skin.py): the values rounded to the adapter packet's counts, send-on-delta on the counts
    and the device clock, the counts back in physical units."""
    counts = to_counts(values)
    keep = cell_rule(SKIN_THRESHOLDS).indices(times, counts)
    return keep, from_counts(counts[keep])


def make_trial(spec):
    rng = np.random.default_rng(spec["seed"])
    obj = OBJECT_TABLE[spec["object"]]
    geometry = pose_geometry(obj, spec["pose"])
    timeline = _Timeline(rng)

    def clock(rate):
        n = int(timeline.end * rate)
        return rng.uniform(0, 1 / rate) + np.arange(n) / rate

    t_tip = clock(FINGERTIP_RATE_HZ)
    t_tip = np.sort(t_tip + rng.normal(0, 5e-5, len(t_tip)))  # USB arrival jitter
    forces, counts = _fingertips(t_tip, timeline, obj, geometry, spec, rng)
    tip_channels = ["%s.F%s" % (f, a) for f in FINGERTIPS for a in AXES]

    t_str = clock(STRETCH_RATE_HZ)
    angles, _ = _finger_state(t_str, timeline, obj, geometry, spec, rng)
    angles = angles.T + rng.normal(0, 0.1, (len(t_str), 5))
    stretch = STRETCH_MM_PER_DEG * angles + rng.normal(0, 0.02, angles.shape)
    str_values = np.column_stack([np.column_stack([angles[:, k], stretch[:, k]]) for k in range(5)])
    str_channels = ["%s.%s" % (f, q) for f in FINGERS for q in ("angle", "stretch")]

    rows_t, rows_v, rows_src = [], [], []
    for c, cell in enumerate(SKIN_CELL_IDS):
        t_cell = clock(SKIN_RATE_HZ)
        values = _skin_samples(t_cell, timeline, obj, geometry, spec, spec["pose"], rng, c)
        keep, sent = skin_packets(t_cell, values)
        rows_t.append(t_cell[keep])
        rows_v.append(sent)
        rows_src.append(np.full(len(keep), cell))
    order = np.argsort(np.concatenate(rows_t), kind="stable")
    skin_channels = list(SKIN_STREAM_CHANNELS)

    streams = {
        "fingertip": Stream(t_tip, forces.astype(np.float32), tip_channels, ["N"] * 12,
                            FINGERTIP_RATE_HZ, kinds=list(FINGERTIP_KINDS) * 4),
        "fingertip_counts": Stream(t_tip, counts.astype(np.int32), tip_channels,
                                   ["count"] * 12, FINGERTIP_RATE_HZ, kinds=[NONE] * 12),
        "skin": Stream(np.concatenate(rows_t)[order],
                       np.concatenate(rows_v)[order].astype(np.float32), skin_channels,
                       list(SKIN_STREAM_UNITS), SKIN_RATE_HZ, event_driven=True,
                       source=np.concatenate(rows_src)[order], sources=list(SKIN_CELL_IDS),
                       kinds=list(SKIN_KINDS)),
        "stretch": Stream(t_str, str_values.astype(np.float32), str_channels,
                          ["deg", "mm"] * 5, STRETCH_RATE_HZ, kinds=list(STRETCH_KINDS) * 5),
    }  # fmt: skip
    labels = {
        "object": spec["object"],
        "pose": spec["pose"],
        "object_pose": object_pose_class(spec["object"], spec["pose"]),
        "material": None,
    }
    meta = {
        "source": "hil_sim.grasp",
        "generator_version": GENERATOR_VERSION,
        "spec": spec,
        "stretch_calibration_mm": [0.0, STRETCH_MM_PER_DEG * max(THETA_MAX_DEG)],
        "phases_s": {k: v for k, v in vars(timeline).items() if isinstance(v, float)},
    }
    return Trial(labels=labels, streams=streams, meta=meta)


def stream_descriptions(trial):
    return {name: s.describe() for name, s in trial.streams.items()}


def simulate(args):
    objects = OBJECTS
    if args.objects:
        objects = tuple(o.strip() for o in args.objects.split(","))
        unknown = [o for o in objects if o not in OBJECTS]
        if unknown:
            raise ValueError("unknown object %s (known: %s)" % (unknown[0], ", ".join(OBJECTS)))
    sessions = getattr(args, "sessions", 1)
    if args.trials_per_pose < 1 or sessions < 1:
        raise ValueError("--trials-per-pose and --sessions must be at least 1")
    specs = session_specs(args.trials_per_pose, args.seed, sessions, objects)
    streams = stream_descriptions(make_trial(specs[0]))
    generator = {"name": "hil_sim.grasp", "version": GENERATOR_VERSION, "seed": args.seed,
                 "trials_per_pose": args.trials_per_pose, "sessions": sessions}  # fmt: skip
    return generate(args.out, "simulated grasps", PAPER_LABEL_SETS, streams, generator,
                    make_trial, specs, args.workers, not args.no_progress)  # fmt: skip
