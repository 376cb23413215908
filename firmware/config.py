"""Settings of the hand's ESP32: wiring, rates, link, encoder. Edit for your build, or put
overrides in config_local.py on the board (it is imported last and wins), so that updating
the firmware never overwrites your wiring.
"""

FIRMWARE_VERSION = (0, 1, 0)

# I2C bus to the TCA9548A multiplexer (ESP32 DevKit defaults).
I2C_ID = 0
I2C_SDA_PIN = 21
I2C_SCL_PIN = 22
I2C_FREQ_HZ = 400_000
MUX_ADDRESS = 0x70  # A0..A2 low; 0x70..0x77

# One entry per finger: (name, kind, mux channel, I2C address, ADC input).
# kind "bendlabs": Bend Labs one-axis angle + stretch sensor (address 0x12, input unused).
# kind "ads1115": a resistive stretch cord read by an ADS1115 input (address 0x48..0x4B).
SENSORS = (
    ("thumb", "bendlabs", 0, 0x12, 0),
    ("index", "bendlabs", 1, 0x12, 0),
    ("middle", "bendlabs", 2, 0x12, 0),
    ("ring", "bendlabs", 3, 0x12, 0),
    ("little", "bendlabs", 4, 0x12, 0),
)
ADS1115_FULL_SCALE_V = 4.096
ADS1115_RATE_SPS = 860

# Calibration of the normalised length L = (stretch - rest) / (full - rest), per sensor, in
# raw stretch counts (Bend Labs: mm * 64). calibrate.py measures these and writes
# calibration.json, which overrides them.
CALIBRATION = {
    "thumb": (0, 1280),
    "index": (0, 1280),
    "middle": (0, 1280),
    "ring": (0, 1280),
    "little": (0, 1280),
}

SAMPLE_RATE_MHZ = 150_000  # 150 Hz
TICK_US = 1000  # spike time resolution
WINDOW_TICKS = 20  # one SPIKES frame per 20 ms

# Serial link to the host. UART_ID None: the USB serial console (stdio), with Ctrl-C
# disabled while streaming. Otherwise a hardware UART on the given pins.
UART_ID = None
UART_BAUD = 921_600
UART_TX_PIN = 17
UART_RX_PIN = 16

AUTOSTART = True  # stream from boot, without waiting for a START command
RAW_AT_START = False
STATUS_INTERVAL_MS = 1000
HELLO_INTERVAL_MS = 10_000
WATCHDOG_MS = 2000
FAULT_RETRY_MS = (100, 5000)  # first and longest delay before retrying a faulted sensor
SEED = None  # None: a fresh seed at each boot; an int makes the spike trains repeatable
BOOT_GRACE_MS = 1500  # window after reset in which Ctrl-C stops main.py (for mpremote)

# Muscle-spindle encoder (Prochazka-type rate model, see spindle.py), in the units of the
# protocol's encoder parameters (shared_protocol.constants.ENCODER_PARAM_NAMES). No resting
# discharge: a relaxed human extensor's afferents are silent until the flexing finger
# stretches the muscle and recruits them ([spindle-recruitment] in docs/references.md); the
# model's 50 and 80 imp/s bases are those of afferents recorded in walking cats ([spindle]).
SPINDLE = {
    "ia_base_hz": 0.0,
    "ia_length_hz_per_mm": 2.0,
    "ia_velocity_gain": 4.3,
    "ii_base_hz": 0.0,
    "ii_length_hz_per_mm": 13.5,
    "fusimotor": 0.0,
    "excursion_mm": 20.0,
    "velocity_tau_ms": 30.0,
    "rate_max_hz": 500.0,
}

# Debugging and the hardware-in-the-loop simulator: a file that receives every emitted spike
# (u32 tick, u16 neuron, little-endian). None on a real hand.
SPIKE_LOG_PATH = None

try:
    from config_local import *  # noqa: F401,F403
except ImportError:
    pass
