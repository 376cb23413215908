"""Heat conduction between a material sample on a hot plate and a palm skin cell: the physics
of the material experiment (hil_sim.material), in one dimension, by explicit finite volumes.

The column under one skin cell, from the plate up, then into the cell:

    hot plate  T_plate(t)                    gap conductance h_ps to the sample's underside
    sample     one layer, 5 mm               top face: air (h_top, T_amb) or the cell
    -- contact face: conductance h_c(P) in series (thermal contact resistance 1/h_c) --
    cell       cover 0.5 mm silicone         contact face: air (h_air, T_amb) when free
               the temperature sensors       on the face between cover and PCB
               PCB 1.0 mm FR-4               a heat source q (the cell's electronics)
               palm 5 mm ABS, back adiabatic

Lateral conduction is left out: 30 s of contact heat a polymer to a depth of sqrt(alpha t),
about 2 mm, small against a 15 mm cell. Every node holds a finite volume of width dx; two
neighbours exchange G (T_j - T_i) with G = 1 / (dx_i / 2k_i + dx_j / 2k_j), a boundary
1 / (1/h + dx / 2k). Explicit Euler in time is stable (and keeps the maximum principle: no
temperature leaves the range of the initial and boundary values) for dt <= C_i / sum(G) at
every node, C_i = rho c dx; Column.stable_dt gives that bound and simulate refuses a larger
step. Cells are dx0 = sqrt(alpha * 0.02 s) at the contact face, growing by 1.2 away from it
(iron 0.68 mm, the polymers 0.05 mm); refine=m splits every cell in m, for convergence
checks (tests/test_material.py: the scheme against the erf solution of two semi-infinite
bodies, and its convergence when the step is halved).

Two semi-infinite bodies in perfect contact take at once the contact temperature
T_c = (e1 T1 + e2 T2) / (e1 + e2), e = sqrt(k rho c) the effusivity ([incropera]),
and inside body 2 T = T_c + (T2 - T_c) erf(x / 2 sqrt(alpha2 t)). The finite layers, the
contact resistance and the plate below make the real column depart from that slowly.

Materials (k W/(m K), rho kg/m3, c J/(kg K); at room temperature):
    wood    red oak (Quercus rubra), across the grain, 12 % moisture: specific gravity 0.63
            (USDA Wood Handbook, FPL-GTR-190, 2010, ch. 5), rho = 0.63 x 1.12 x 1000 = 706,
            k = G (0.1941 + 0.004064 M) + 0.01864 = 0.172 and c = 1650 at 25 C (ch. 4,
            eqs. 4-7 to 4-9): e = 447. Incropera's table A.3 (oak, cross grain: 545 kg/m3,
            2385, 0.17) gives 470; the "oak about 380" of other tables is a drier, lighter oak.
            Softwoods (e near 300) would put wood 1.5 C below PVC; oak is the one the
            paper's "wood and PVC are hard to tell apart" fits.
    iron    pure iron (Incropera table A.1, 300 K): 80.2, 7870, 447: e = 16,800
    PVC     rigid (unplasticised) PVC: 0.16, 1390, 960 (polymer handbooks: 0.14-0.19 W/(m K),
            1380-1410 kg/m3, 0.9-1.05 kJ/(kg K)): e = 462
    LDPE    0.33, 920, 2000 (handbooks: 0.30-0.35 W/(m K), 910-925 kg/m3, 1.9-2.3 kJ/(kg K)):
            e = 779
The four effusivities agree with the handbook figures of docs/references.md (oak 380,
iron 16,000, PVC 450, LDPE 760-870) within the spread of the handbooks.

The skin cell (its construction is not published in enough detail; these are assumptions):
    cover   0.5 mm silicone elastomer (Sylgard 184-class PDMS: 0.27, 1030, 1460; e = 637)
    PCB     1.0 mm FR-4 through the plane (laminate datasheets 0.25-0.35; 0.30, 1850, 1100)
    palm    5 mm ABS (0.17, 1050, 1400), adiabatic behind (30 s reach about 2 mm into it)
    sensor  a small IC on the PCB under the cover; its package (about 0.9 mm of epoxy mould
            compound, k 0.8, rho 1950, c 880) lags the face it sits on with the slowest
            conduction mode of a slab heated from one side, tau = 4 L^2 / (pi^2 alpha) =
            0.7 s; each sensor of the hand draws tau from 0.5-0.9 s.
    heat    the cell's electronics keep it above the air: the source q is what holds the
            sensor at its starting temperature in still air (15-130 W/m2, 3-25 mW a cell).

Boundaries:
    h_top   upward-facing hot sample in room air: laminar natural convection
            Nu = 0.54 Ra^1/4 (Incropera, upper face of a hot plate) with L = A/P = 25 mm
            and dT = 20 K gives 7.3 W/(m2 K), radiation 4 eps sigma T^3 with eps 0.9
            another 5.9: 13 W/(m2 K)
    h_air   a free cell faces down: Nu = 0.27 Ra^1/4 (lower face of a hot plate) at dT = 7 K
            gives 2.8, radiation 5.5: 8.5 W/(m2 K)
    h_ps    the sample rests under its own weight (tens of Pa) on the plate: the contact is
            an air gap of 50-150 um (flatness), k_air / gap = 200-600 W/(m2 K)
    h_c     palm cover on the sample: contact conductance h_c = h_ref (P / P_ref)^0.95 with
            the exponent of conforming rough contacts (Mikic 1974; Yovanovich 2005, IEEE
            Trans. Compon. Packag. Technol. 28(2)); h_ref = 3000 W/(m2 K) at 10 kPa is an
            estimate (an air gap of about 9 um, or metal-polymer contact data of order
            10^3-10^4): 1/h_ref is a fifth of the cover's own resistance (0.5 mm / 0.27),
            so the press changes the heating rate by some percent, not the contact
            temperature.
"""

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Material:
    name: str
    k: float  # thermal conductivity, W/(m K)
    rho: float  # density, kg/m3
    c: float  # specific heat, J/(kg K)

    @property
    def effusivity(self):
        """e = sqrt(k rho c), W s^0.5 / (m2 K)."""
        return math.sqrt(self.k * self.rho * self.c)

    @property
    def diffusivity(self):
        """alpha = k / (rho c), m2/s."""
        return self.k / (self.rho * self.c)

    def describe(self):
        return {
            "name": self.name, "k_w_per_m_k": self.k, "rho_kg_per_m3": self.rho,
            "c_j_per_kg_k": self.c, "effusivity": round(self.effusivity, 1),
            "diffusivity_m2_per_s": self.diffusivity,
        }  # fmt: skip


RED_OAK = Material("red oak, across the grain, 12 % moisture", 0.172, 706.0, 1650.0)
IRON = Material("iron", 80.2, 7870.0, 447.0)
PVC = Material("rigid PVC", 0.16, 1390.0, 960.0)
LDPE = Material("LDPE", 0.33, 920.0, 2000.0)
SILICONE = Material("silicone elastomer (PDMS)", 0.27, 1030.0, 1460.0)
FR4 = Material("FR-4, through the plane", 0.30, 1850.0, 1100.0)
ABS = Material("ABS", 0.17, 1050.0, 1400.0)

# The label names of neurohand.dataset.labels.MATERIALS -> what the samples are made of.
SAMPLE_MATERIALS = {"wood": RED_OAK, "iron": IRON, "PVC": PVC, "LDPE": LDPE}


@dataclass(frozen=True)
class Layer:
    material: Material
    thickness_m: float

    def describe(self):
        return {"material": self.material.name, "thickness_mm": self.thickness_m * 1e3}


SAMPLE_THICKNESS_M = 5e-3  # not in the paper: the same common plate stock for all four
CELL_LAYERS = (Layer(SILICONE, 0.5e-3), Layer(FR4, 1.0e-3), Layer(ABS, 5e-3))
SENSOR_FACE = 1  # the sensors sit on the face in front of cell layer 1 (cover | PCB)
SOURCE_LAYER = 1  # the electronics heat the PCB's first node

H_TOP = 13.0  # W/(m2 K), sample top in air (module docstring)
H_AIR = 8.5  # W/(m2 K), a free cell's face in air
H_PLATE = 400.0  # W/(m2 K), sample on the plate
H_REF = 3000.0  # W/(m2 K), palm-sample contact at P_REF
P_REF = 10e3  # Pa
H_EXPONENT = 0.95

GRID_TIME_S = 0.02  # dx0 = sqrt(alpha * GRID_TIME_S) at the contact face
GRID_GROWTH = 1.2


def contact_temperature(e1, t1, e2, t2):
    """The contact temperature of two semi-infinite bodies (effusivities e, temperatures t)."""
    return (e1 * t1 + e2 * t2) / (e1 + e2)


def contact_conductance(pressure_pa, h_ref=H_REF, p_ref=P_REF, exponent=H_EXPONENT):
    """h_c (W/(m2 K)) of the palm cover on a sample at contact pressure P (Pa); 0 at P <= 0."""
    p = np.maximum(np.asarray(pressure_pa, dtype=np.float64), 0.0)
    return h_ref * (p / p_ref) ** exponent


def _layer_sizes(layer, growth=GRID_GROWTH):
    """Cell widths of a layer, from the face nearer the contact; they sum to its thickness."""
    dx0 = math.sqrt(layer.material.diffusivity * GRID_TIME_S)
    sizes = [dx0]
    while sum(sizes) < layer.thickness_m * (1 - 1e-9):
        sizes.append(sizes[-1] * growth)
    sizes = np.array(sizes if len(sizes) > 1 else sizes * 2)
    return sizes * (layer.thickness_m / sizes.sum())


class Column:
    """The 1-D column under a skin cell (module docstring), for n cells side by side.

    Nodes run from the sample's underside (node 0) to its top (self.top), then from the
    cell's contact face (self.face = top + 1) to the back of the palm. sample_layers are
    listed from the contact face down, cell_layers from the contact face in."""

    def __init__(self, sample_layers, cell_layers=CELL_LAYERS, sensor_face=SENSOR_FACE,
                 source_layer=SOURCE_LAYER, refine=1):  # fmt: skip
        parts = []  # (sizes, material) in node order
        for layer in sample_layers:
            parts.insert(0, (_layer_sizes(layer)[::-1], layer.material))
        self.top = sum(len(s) * refine for s, _ in parts) - 1
        starts = []
        for layer in cell_layers:
            starts.append(sum(len(s) * refine for s, _ in parts))
            parts.append((_layer_sizes(layer), layer.material))
        dx, k, rc = [], [], []
        for sizes, material in parts:
            fine = np.repeat(sizes / refine, refine)
            dx.append(fine)
            k.append(np.full(len(fine), material.k))
            rc.append(np.full(len(fine), material.rho * material.c))
        self.dx = np.concatenate(dx)
        self.k = np.concatenate(k)
        self.capacity = np.concatenate(rc) * self.dx  # J/(m2 K) per node
        self.half = self.dx / (2 * self.k)  # m2 K / W, node centre to its face
        self.face = self.top + 1
        self.n_nodes = len(self.dx)
        self.g = 1.0 / (self.half[:-1] + self.half[1:])  # between node j and j + 1
        self.g[self.top] = 0.0  # the contact, set per step
        self.sensor = starts[sensor_face]  # the node behind the sensor face
        self.source = starts[source_layer]
        if not 0 < sensor_face <= source_layer < len(cell_layers):
            raise ValueError("the sensor face must lie inside the cell, at or before the source")
        self.refine = refine
        self.sample_layers = tuple(sample_layers)
        self.cell_layers = tuple(cell_layers)

    def boundary(self, node, h):
        """Conductance from a node's centre through its outer face and a film h."""
        h = np.asarray(h, dtype=np.float64)
        return np.where(h > 0, 1.0 / (self.half[node] + 1.0 / np.maximum(h, 1e-300)), 0.0)

    def contact(self, h_c):
        """Conductance between the sample's top node and the cell's face node (0: apart)."""
        h_c = np.asarray(h_c, dtype=np.float64)
        through = self.half[self.top] + self.half[self.face]
        return np.where(h_c > 0, 1.0 / (through + 1.0 / np.maximum(h_c, 1e-300)), 0.0)

    def face_temperature(self, temps, face):
        """Temperature on the face in front of node `face` (between face - 1 and face)."""
        a, b = 1.0 / self.half[face - 1], 1.0 / self.half[face]
        return (a * temps[..., face - 1] + b * temps[..., face]) / (a + b)

    def sensor_temperature(self, temps):
        return self.face_temperature(temps, self.sensor)

    def stable_dt(self, h_c_max, h_plate=H_PLATE, h_top=H_TOP, h_air=H_AIR):
        """The largest explicit step that keeps every node's update a convex combination."""
        total = np.zeros(self.n_nodes)
        total[:-1] += self.g
        total[1:] += self.g
        total[0] += float(np.max(self.boundary(0, h_plate)))
        contact = float(np.max(self.contact(h_c_max)))
        total[self.top] += max(contact, float(np.max(self.boundary(self.top, h_top))))
        total[self.face] += max(contact, float(np.max(self.boundary(self.face, h_air))))
        return float(np.min(self.capacity / total))

    def steady_state(self, t_plate, t_amb, t_sensor, h_plate=H_PLATE, h_top=H_TOP,
                     h_air=H_AIR):  # fmt: skip
        """The free column before contact, settled: the sample conducting from the plate to
        the air, each cell held at t_sensor (n,) on its sensor face by the source q it needs.
        Returns (temperatures (n, nodes), q (n,) W/m2)."""
        t_sensor = np.atleast_1d(np.asarray(t_sensor, dtype=np.float64))
        n = len(t_sensor)
        temps = np.empty((n, self.n_nodes))
        # sample: one flux from the plate through every node to the air
        resist = np.concatenate(
            [[1.0 / self.boundary(0, h_plate)], 1.0 / self.g[: self.top],
             [1.0 / self.boundary(self.top, h_top)]]
        )  # fmt: skip
        flux = (t_plate - t_amb) / resist.sum()
        temps[:, : self.top + 1] = t_plate - flux * np.cumsum(resist[:-1])
        # cell: q flows from the source node out through the face; nothing behind it
        cell_resist = np.concatenate(
            [[1.0 / self.boundary(self.face, h_air)], 1.0 / self.g[self.face : self.source]]
        )
        rise = np.cumsum(cell_resist)  # K per W/m2 from the air to each node up to the source
        q = (t_sensor - t_amb) / (rise[self.sensor - 1 - self.face] + self.half[self.sensor - 1])
        temps[:, self.face : self.source + 1] = t_amb + q[:, None] * rise[None, :]
        temps[:, self.source + 1 :] = temps[:, self.source : self.source + 1]
        return temps, q

    def simulate(self, temps, q, dt, h_contact, t_amb, t_plate, h_plate=H_PLATE, h_top=H_TOP,
                 h_air=H_AIR, faces=None):  # fmt: skip
        """Step the columns from temps (n, nodes): h_contact (steps, n) W/(m2 K) (0: not in
        contact, the faces in air), t_amb and t_plate (steps,). Returns the temperatures of
        `faces` (default: the sensor face) after each step, (steps + 1, n, len(faces)), the
        first row the start, and the final temperatures."""
        h_contact = np.asarray(h_contact, dtype=np.float64)
        faces = [self.sensor] if faces is None else list(faces)
        limit = self.stable_dt(h_contact.max(initial=0.0), h_plate, h_top, h_air)
        if dt > limit * (1 + 1e-9):
            raise ValueError("time step %.3g s above the stable %.3g s" % (dt, limit))
        temps = np.array(temps, dtype=np.float64)
        n_steps, n = h_contact.shape
        scale = dt / self.capacity
        g_plate = float(self.boundary(0, h_plate))
        # the fixed part of one step, new = temps @ step: conduction inside the sample and
        # the cell, and the plate's pull on node 0 (its temperature added per step)
        lap = np.zeros((self.n_nodes, self.n_nodes))
        j = np.arange(self.n_nodes - 1)
        lap[j, j + 1] = lap[j + 1, j] = self.g
        lap[j, j] -= self.g
        lap[j + 1, j + 1] -= self.g
        lap[0, 0] -= g_plate
        step = np.eye(self.n_nodes) + lap.T * scale[None, :]
        top, face, src = self.top, self.face, self.source
        contact = self.contact(h_contact)  # (steps, n)
        free = (h_contact <= 0).astype(np.float64)
        top_gain, face_gain = contact * scale[top], contact * scale[face]
        top_air = float(self.boundary(top, h_top)) * scale[top] * free
        face_air = float(self.boundary(face, h_air)) * scale[face] * free
        t_amb = np.broadcast_to(np.asarray(t_amb, dtype=np.float64), (n_steps,))
        plate_in = (
            g_plate * scale[0] * np.broadcast_to(np.asarray(t_plate, dtype=np.float64), (n_steps,))
        )
        heat = np.broadcast_to(np.asarray(q, dtype=np.float64), (n,)) * scale[src]
        weights = np.zeros((self.n_nodes, len(faces)))  # temps @ weights: the faces
        for m, f in enumerate(faces):
            a, b = 1.0 / self.half[f - 1], 1.0 / self.half[f]
            weights[f - 1, m], weights[f, m] = a / (a + b), b / (a + b)
        out = np.empty((n_steps + 1, n, len(faces)))
        out[0] = temps @ weights
        for s in range(n_steps):
            new = temps @ step
            new[:, 0] += plate_in[s]
            new[:, src] += heat
            across = temps[:, face] - temps[:, top]
            new[:, top] += top_gain[s] * across + top_air[s] * (t_amb[s] - temps[:, top])
            new[:, face] += face_air[s] * (t_amb[s] - temps[:, face]) - face_gain[s] * across
            temps = new
            out[s + 1] = temps @ weights
        return out, temps


def first_order_lag(x, dt, tau, y0=None):
    """Each sensor's reading y of its input x (steps, n), sampled every dt, through
    dy/dt = (x - y) / tau with tau (n, m), one per sensor; the input over a step is the mean
    of its ends. y starts at y0 (default x[0]). Returns (steps, n, m)."""
    x = np.asarray(x, dtype=np.float64)
    tau = np.asarray(tau, dtype=np.float64)
    keep = 1.0 - np.exp(-dt / tau)
    y = np.empty(x.shape + tau.shape[-1:])
    state = np.broadcast_to(x[0][:, None] if y0 is None else y0, tau.shape).copy()
    y[0] = state
    for s in range(1, len(x)):
        state += (0.5 * (x[s - 1] + x[s])[:, None] - state) * keep
        y[s] = state
    return y


def semi_infinite_profile(x, t, t_c, t_start, diffusivity):
    """T(x, t) inside a semi-infinite body that started at t_start and whose face is held at
    t_c from t = 0: t_c + (t_start - t_c) erf(x / (2 sqrt(alpha t)))."""
    t = np.asarray(t, dtype=np.float64)
    arg = x / (2.0 * np.sqrt(diffusivity * np.maximum(t, 1e-300)))
    erf = np.array([math.erf(a) for a in np.ravel(arg)]).reshape(np.shape(arg))
    return t_c + (t_start - t_c) * erf


SENSOR_LAG_S = 0.7  # the mean of the hand's sensors (module docstring)


def contact_response(material, duration_s=30.0, t_plate=50.0, t_amb=24.0, t_cell=31.0,
                     pressure_pa=15e3, lag_s=SENSOR_LAG_S, thickness_m=SAMPLE_THICKNESS_M,
                     dt=0.004, refine=1):  # fmt: skip
    """One cell pressed at constant pressure on a sample of `material` from t = 0, without
    noise. Returns (times (steps + 1,), sensor face temperature, sensor reading after the
    lag, the ideal contact temperature of the two faces before contact)."""
    column = Column([Layer(material, thickness_m)], refine=refine)
    temps, q = column.steady_state(t_plate, t_amb, [t_cell])
    steps = int(round(duration_s / dt))
    h = np.full((steps, 1), float(contact_conductance(pressure_pa)))
    faces, _ = column.simulate(temps, q, dt, h, t_amb, t_plate)
    reading = first_order_lag(faces[:, :, 0], dt, np.array([[lag_s]]))[:, 0, 0]
    t_c = contact_temperature(
        material.effusivity, temps[0, column.top], CELL_LAYERS[0].material.effusivity,
        temps[0, column.face],
    )  # fmt: skip
    return np.arange(steps + 1) * dt, faces[:, 0, 0], reading, t_c
