"""Every constant of the neurohand spike protocol, defined once.

The firmware, the host, the C fast path (through its build script) and the tests
all import these names; nothing else spells a protocol number. SPEC.md is the
prose version of this file.
"""

try:
    from micropython import const  # literal: MicroPython's compiler folds const() by it
except ImportError:  # CPython: the stand-in of compat.py, the one shim
    from .compat import micropython

    const = micropython.const


PROTOCOL_VERSION = const(1)  # major: frames of another major version are rejected
PROTOCOL_MINOR = const(1)  # minor: additions a version-1 receiver may ignore (1: SESSION)

# Frame types: the low nibble of a frame's first byte (the high nibble is the version).
HELLO = const(0)
SPIKES = const(1)
RAW = const(2)
STATUS = const(3)
COMMAND = const(4)
ACK = const(5)
SESSION = const(6)  # protocol 1.1: a session's parameters without its layout (SPEC 2.7)
FRAME_TYPE_NAMES = ("HELLO", "SPIKES", "RAW", "STATUS", "COMMAND", "ACK", "SESSION")

# Frame geometry.
DELIMITER = const(0)  # ends every frame; never appears inside a COBS-encoded frame
HEADER_SIZE = const(2)  # version/type byte, sequence byte
CRC_SIZE = const(2)  # CRC-16/CCITT-FALSE, little-endian, over header and payload
MAX_BODY = const(508)  # header + payload + CRC, before COBS
MAX_PAYLOAD = const(504)  # MAX_BODY - HEADER_SIZE - CRC_SIZE
MAX_ENCODED = const(510)  # COBS of MAX_BODY: one code byte per 254 data bytes, plus one
MAX_WIRE = const(511)  # MAX_ENCODED + the delimiter
SEQ_MODULO = const(256)
# A receiver remembers this many frames without a checked time (ACK, RAW, ...) since the
# last frame whose time it checked, for placing a restart whose HELLO was lost (SPEC 1.5).
UNCHECKED_MAX = const(16)

# Session defaults (announced in HELLO; a SPIKES frame is read with them).
DEFAULT_TICK_US = const(1000)
DEFAULT_WINDOW_TICKS = const(20)
MAX_WINDOW_TICKS = const(256)  # keeps one neuron's worst case well inside a frame
TIME_MODULO = const(65536)  # frames carry the low 16 bits of tick times

# SPIKES bitstream.
COUNT_K_BITS = const(2)  # Rice parameter of the per-neuron spike counts, chosen per frame
SUBSET_FIELD_BITS = const(16)  # first neuron and neuron count, when a frame covers a subset

# HELLO fixed prefix (the rest of HELLO is variable-length, see messages.py).
HELLO_FIXED_SIZE = const(23)
MAX_DEVICE_ID = const(32)
# The HELLO payload bytes that a SESSION frame repeats (session .. n_neurons) and where the
# sample rate lies; the rest of the payload is the session's layout (SPEC 2.7).
HELLO_PARAMETERS_SIZE = const(14)
HELLO_RATE_OFFSET = const(18)
SESSION_SIZE = const(20)

# STATUS: these u32 counters in this order, then u8 n_sensors, then per sensor u8 state and
# u16 fault count.
STATUS_COUNTERS = (
    "now_ticks",  # the device clock
    "samples",  # sample steps taken
    "missed_samples",  # sample slots skipped because the loop ran late
    "spikes",  # spikes generated
    "spikes_dropped",  # spikes merged into an earlier one in the same tick, or lost
    "frames",  # frames sent
    "queue_overflows",  # frames the serial port could not take whole (lost)
    "rx_errors",  # damaged frames received from the host
)
STATUS_FIXED_SIZE = const(33)
SENSOR_OK = const(0)
SENSOR_FAULTED = const(1)
SENSOR_DISABLED = const(2)

# COMMAND codes (host -> device).
CMD_START = const(1)
CMD_STOP = const(2)
CMD_RAW = const(3)  # u8: 1 on, 0 off
CMD_SAMPLE_RATE = const(4)  # u32: millihertz
CMD_ENCODER_PARAM = const(5)  # u8 parameter id, f32 value
CMD_PING = const(6)  # u32 token; the ACK adds the device clock in microseconds
CMD_HELLO = const(7)  # ask for a HELLO
CMD_STATUS = const(8)  # ask for a STATUS
CMD_SEED = const(9)  # u32: seed of the on-device spike generator
CMD_RESET = const(10)  # soft reset; a new session follows
COMMAND_ARG_FORMATS = {  # struct formats of the arguments that follow the command code
    CMD_START: "",
    CMD_STOP: "",
    CMD_RAW: "<B",
    CMD_SAMPLE_RATE: "<I",
    CMD_ENCODER_PARAM: "<Bf",
    CMD_PING: "<I",
    CMD_HELLO: "",
    CMD_STATUS: "",
    CMD_SEED: "<I",
    CMD_RESET: "",
}
COMMAND_NAMES = {
    CMD_START: "start",
    CMD_STOP: "stop",
    CMD_RAW: "raw",
    CMD_SAMPLE_RATE: "sample_rate",
    CMD_ENCODER_PARAM: "encoder_param",
    CMD_PING: "ping",
    CMD_HELLO: "hello",
    CMD_STATUS: "status",
    CMD_SEED: "seed",
    CMD_RESET: "reset",
}

# Spindle encoder parameters settable with CMD_ENCODER_PARAM (f32 values, in these units).
PARAM_IA_BASE_HZ = const(0)
PARAM_IA_LENGTH_HZ_PER_MM = const(1)
PARAM_IA_VELOCITY_GAIN = const(2)  # Hz per (mm/s)^0.6
PARAM_II_BASE_HZ = const(3)
PARAM_II_LENGTH_HZ_PER_MM = const(4)
PARAM_FUSIMOTOR = const(5)  # 0..1, the model's EMG / gamma drive term
PARAM_EXCURSION_MM = const(6)  # muscle stretch that full calibrated stretch (L = 1) stands for
PARAM_VELOCITY_TAU_MS = const(7)  # low-pass time constant of the length derivative
PARAM_RATE_MAX_HZ = const(8)
ENCODER_PARAM_NAMES = (
    "ia_base_hz",
    "ia_length_hz_per_mm",
    "ia_velocity_gain",
    "ii_base_hz",
    "ii_length_hz_per_mm",
    "fusimotor",
    "excursion_mm",
    "velocity_tau_ms",
    "rate_max_hz",
)
# What the device accepts for each, in order: the ranges inside which its fixed-point
# spindle arithmetic stays exact and within small ints (firmware/spindle.py).
ENCODER_PARAM_RANGES = (
    (-1000.0, 1000.0),  # ia_base_hz
    (-100.0, 100.0),  # ia_length_hz_per_mm
    (0.0, 100.0),  # ia_velocity_gain
    (-1000.0, 1000.0),  # ii_base_hz
    (-100.0, 100.0),  # ii_length_hz_per_mm
    (0.0, 1.0),  # fusimotor
    (0.0, 50.0),  # excursion_mm
    (0.1, 10000.0),  # velocity_tau_ms
    (0.0, 1000.0),  # rate_max_hz
)

# ACK result codes.
ACK_OK = const(0)
ACK_UNKNOWN_COMMAND = const(1)
ACK_BAD_ARGUMENT = const(2)
ACK_REFUSED = const(3)

# Afferent (neuron model) codes of the neuron address map, shared by the device's
# spindle encoder and the host's receptor encoders.
AFFERENT_IA = const(0)  # muscle spindle primary
AFFERENT_II = const(1)  # muscle spindle secondary
AFFERENT_SA = const(2)  # slowly adapting mechanoreceptor (Merkel)
AFFERENT_RA = const(3)  # rapidly adapting mechanoreceptor (Meissner, Pacinian for vibration)
AFFERENT_THERMO = const(4)  # heat-sensitive thermoreceptor
AFFERENT_DIFF = const(5)  # differentiator neuron
AFFERENT_NAMES = ("Ia", "II", "SA", "RA", "thermo", "diff")

# Sensor kinds of the HELLO sensor list.
SENSOR_BENDLABS_1AXIS = const(1)
SENSOR_ADS1115 = const(2)
SENSOR_OPTOFORCE = const(3)
SENSOR_SKIN_CELL = const(4)
SENSOR_KIND_NAMES = {1: "bendlabs_1axis", 2: "ads1115", 3: "optoforce", 4: "skin_cell"}
NO_CHANNEL = const(255)  # a sensor not behind a multiplexer channel

# Quantities of RAW channels (value = int16 count * scale, in the unit named).
QTY_ANGLE_DEG = const(0)
QTY_STRETCH_MM = const(1)
QTY_VOLT = const(2)
QTY_FORCE_N = const(3)
QTY_ACCEL_G = const(4)
QTY_TEMP_C = const(5)
QUANTITY_NAMES = ("angle_deg", "stretch_mm", "volt", "force_n", "accel_g", "temp_c")
RAW_MISSING = const(-32768)  # int16 value of a channel with no reading (faulted sensor)
