"""The hand's host-side channels and receptor neurons: the one definition that the sensor
drivers, the encoders, the datasets and the networks read.

Channels are the scalar signals the host reads (a fingertip's force along one axis, one skin
cell's temperature sensor, ...), in a fixed order; neurons are the receptor models that encode
them, each bound to one channel. The paper's hand (section "Encoding"):

    fingertips  4 OptoForce 3-axis sensors, 350 Hz     12 force channels, SA + RA each
    palm skin   7 cells, 250 Hz, event-driven           per cell 3 force (SA + RA each),
                                                        3 acceleration (RA), 2 temperature
                                                        (thermoreceptor)

which makes 12 + 7 x 8 = 68 channels and 24 + 7 x 11 = 101 neurons. The stretch sensors are
encoded on the ESP32; their neurons come from its HELLO, not from here.
"""

from dataclasses import dataclass

FINGERTIPS = ("thumb", "index", "middle", "ring")  # OptoForce DAQ channel order
AXES = ("x", "y", "z")
SKIN_CELL_IDS = (1, 2, 3, 4, 5, 6, 7)  # the palm's cells; the skin adapter's ids
SKIN_FORCES = 3
SKIN_ACCELERATIONS = 3
SKIN_TEMPERATURES = 2

# The "skin" stream of a dataset: one row per cell update, these columns (the layout's order).
SKIN_STREAM_CHANNELS = ("force0", "force1", "force2", "acc_x", "acc_y", "acc_z", "temp0", "temp1")
SKIN_STREAM_UNITS = ("N", "N", "N", "g", "g", "g", "C", "C")

FINGERTIP_RATE_HZ = 350.0  # OptoForce DAQ speed code 3 (333 Hz nominal; the paper's 350)
SKIN_RATE_HZ = 250.0

# Channel quantities (units of the values the drivers deliver).
FORCE = "force_N"
ACCELERATION = "acceleration_g"
TEMPERATURE = "temperature_C"

# Receptor types.
SA = "SA"  # slowly adapting: codes the force
RA = "RA"  # rapidly adapting: codes the magnitude of its rate of change
THERMO = "thermo"  # Izhikevich RA behind the half-Gaussian temperature tuning

# Which receptors encode a channel of each (group, quantity).
RECEPTORS = {FORCE: (SA, RA), ACCELERATION: (RA,), TEMPERATURE: (THERMO,)}


@dataclass(frozen=True)
class Channel:
    group: str  # "fingertip" or "skin": the source, and the stream its samples arrive in
    sensor: str  # "thumb" ... or "cell3"
    quantity: str  # FORCE, ACCELERATION, TEMPERATURE
    index: int  # axis or element within the sensor (0..2 force axes, 0..1 temperatures)

    @property
    def name(self):
        if self.group == "fingertip":
            return "%s.F%s" % (self.sensor, AXES[self.index])
        short = {FORCE: "force", ACCELERATION: "acc", TEMPERATURE: "temp"}[self.quantity]
        return "%s.%s%d" % (self.sensor, short, self.index)


@dataclass(frozen=True)
class Neuron:
    channel: int  # index into Layout.channels
    receptor: str  # SA, RA, THERMO


class Layout:
    """Channels and neurons of a hand: fingertip sensors and skin cells as configured.

    Within a group the channels are in the order its driver delivers a sample's values:
    fingertip: for each sensor Fx Fy Fz; skin: for each cell 3 forces, 3 accelerations,
    2 temperatures. Neuron ids follow the channels, each channel's receptors in the order
    of RECEPTORS.
    """

    def __init__(self, fingertips=FINGERTIPS, skin_cell_ids=SKIN_CELL_IDS):
        self.fingertips = tuple(fingertips)
        self.skin_cell_ids = tuple(skin_cell_ids)
        if len(set(self.skin_cell_ids)) != len(self.skin_cell_ids):
            raise ValueError("skin cell ids must be distinct")
        channels = []
        for sensor in self.fingertips:
            channels += [Channel("fingertip", sensor, FORCE, k) for k in range(3)]
        for cell in self.skin_cell_ids:
            name = "cell%d" % cell
            channels += [Channel("skin", name, FORCE, k) for k in range(SKIN_FORCES)]
            channels += [Channel("skin", name, ACCELERATION, k) for k in range(SKIN_ACCELERATIONS)]
            channels += [Channel("skin", name, TEMPERATURE, k) for k in range(SKIN_TEMPERATURES)]
        self.channels = tuple(channels)
        self.neurons = tuple(
            Neuron(i, receptor)
            for i, channel in enumerate(self.channels)
            for receptor in RECEPTORS[channel.quantity]
        )

    def group_channels(self, group):
        """Indices of the channels of one group, in the order of its samples."""
        return [i for i, c in enumerate(self.channels) if c.group == group]

    def neurons_of(self, channel_index):
        return [k for k, n in enumerate(self.neurons) if n.channel == channel_index]

    @property
    def n_channels(self):
        return len(self.channels)

    @property
    def n_neurons(self):
        return len(self.neurons)

    def neuron_names(self):
        return ["%s.%s" % (self.channels[n.channel].name, n.receptor) for n in self.neurons]


# The neuron groups a classifier's inputs are chosen by (training --sensors, Table II of the
# paper): "all" leaves the temperatures out, as the paper's object task does.
SENSOR_SETS = {
    "all": ("fingertip", "skin-force", "skin-accel", "proprio"),  # no temperature (paper)
    "fingertip": ("fingertip",),
    "skin-force": ("skin-force",),
    "skin-accel": ("skin-accel",),
    "proprio": ("proprio",),
    "no-skin": ("fingertip", "proprio"),  # what a hand whose skin is lost still senses
    "no-fingertip": ("skin-force", "skin-accel", "proprio"),  # likewise its fingertip DAQ
}


# The hand's sensors that can be lost live (a DAQ or skin adapter unplugged: live/runner.py),
# by the runner's source names, and the neuron groups each feeds.
LIVE_SOURCES = {"skin": ("skin-force", "skin-accel", "skin-temp"), "optoforce": ("fingertip",)}


def source_columns(groups, names):
    """Per name, the indices in a list of group names of what that source feeds: a live
    source (LIVE_SOURCES) or a group itself (another hand's stream); ValueError for a name
    that feeds none of them."""
    out = []
    for name in names:
        wanted = LIVE_SOURCES.get(name, (name,))
        columns = [k for k, g in enumerate(groups) if g in wanted]
        if not columns:
            known = list(LIVE_SOURCES) + [g for g in dict.fromkeys(groups)]
            raise ValueError("no inputs of source %r (these inputs have %s)"
                             % (name, ", ".join(dict.fromkeys(known))))  # fmt: skip
        out.append(columns)
    return out


def select(groups, sensors):
    """Indices of the neurons of a sensor set (SENSOR_SETS key) in a list of group names."""
    try:
        wanted = SENSOR_SETS[sensors]
    except KeyError:
        raise ValueError(
            "unknown sensor set %r (one of %s)" % (sensors, ", ".join(SENSOR_SETS))
        ) from None
    return [k for k, g in enumerate(groups) if g in wanted]
