"""Every integer the device's hot path computes stays a small int (below 2**30 in magnitude,
MicroPython's range on 32-bit ports such as the ESP32), at the extremes of what it accepts.

The hot-path functions are run under CPython with every arithmetic operation rewritten to
check its result (an AST transform of the unmodified source), so each intermediate of each
product, shift and sum is seen, not only the values that end up stored. The unix port on
this 64-bit machine cannot show it: its small ints reach 2**62. test_firmware.py checks the
other half in the real interpreter: no heap growth at the same extremes.
"""

import ast
import random
import sys
import time
import types
from array import array

import pytest
from conftest import ROOT

import shared_protocol
from shared_protocol import compat
from shared_protocol.constants import ENCODER_PARAM_NAMES, ENCODER_PARAM_RANGES

SMALL_INT = 2**30
HOT = {
    "spindle.py": ("draw_exp", "_mul_div", "update", "emit"),
    "spikes.py": ("_count_k", "_encode"),
    "crc16.py": ("_crc16",),
    "cobs.py": ("_encode",),
    "sender.py": ("place_spike",),
}


class _Widest:
    def __init__(self):
        self.value = 0

    def __call__(self, x):
        if isinstance(x, int):
            self.value = max(self.value, abs(x))
        return x


class _CheckArithmetic(ast.NodeTransformer):
    """Wraps every BinOp (and the BinOp of every augmented assignment) in the named
    functions in a call to _seen(...)."""

    def __init__(self, functions):
        self.functions = functions
        self.inside = False

    def visit_FunctionDef(self, node):
        was, self.inside = self.inside, self.inside or node.name in self.functions
        self.generic_visit(node)
        self.inside = was
        return node

    def visit_BinOp(self, node):
        self.generic_visit(node)
        if not self.inside:
            return node
        return ast.Call(ast.Name("_seen", ast.Load()), [node], [])

    def visit_AugAssign(self, node):
        self.generic_visit(node)
        if not self.inside:
            return node
        load = ast.parse(ast.unparse(node.target), mode="eval").body
        value = ast.Call(ast.Name("_seen", ast.Load()), [ast.BinOp(load, node.op, node.value)], [])
        return ast.Assign([node.target], value, lineno=node.lineno)


def _load_checked(path, package, functions, widest):
    tree = _CheckArithmetic(set(functions)).visit(ast.parse(path.read_text()))
    module = types.ModuleType(path.stem + "_checked")
    module.__package__ = package
    module._seen = widest
    exec(compile(ast.fix_missing_locations(tree), str(path), "exec"), module.__dict__)
    return module


@pytest.fixture
def micropython_stub(monkeypatch):
    monkeypatch.setitem(sys.modules, "micropython", compat.micropython)


class _Sink:
    def __init__(self):
        self.spikes = 0

    def add_spikes(self, neurons, ticks, n):
        self.spikes += n


def _corner(which):
    """Encoder parameters at the ends of ENCODER_PARAM_RANGES: "high" (the fastest velocity
    filter, the longest excursion, the largest gains and offsets), "negative" (the same with
    the offsets and length gains at their negative ends), "low" and "slow" (high with the
    slowest filter)."""
    low = dict(zip(ENCODER_PARAM_NAMES, (r[0] for r in ENCODER_PARAM_RANGES)))
    high = dict(zip(ENCODER_PARAM_NAMES, (r[1] for r in ENCODER_PARAM_RANGES)))
    if which == "low":
        return dict(low, rate_max_hz=high["rate_max_hz"])
    out = dict(high, velocity_tau_ms=low["velocity_tau_ms"])
    if which == "negative":
        for name in ("ia_base_hz", "ia_length_hz_per_mm", "ii_base_hz", "ii_length_hz_per_mm"):
            out[name] = low[name]
    if which == "slow":
        out["velocity_tau_ms"] = high["velocity_tau_ms"]
    return out


# 1 Hz and the five-sensor hand's fastest rate (the ends of what CMD_SAMPLE_RATE accepts;
# the arithmetic's own limit is 500 Hz, the sensors'), and the usual 150 Hz.
PERIODS_US = (1_000_000, 6_667, 2_400, 2_000)


@pytest.mark.slow
@pytest.mark.parametrize("period_us", PERIODS_US)
@pytest.mark.parametrize("corner", ["high", "negative", "low", "slow"])
def test_spindle_arithmetic_stays_small(micropython_stub, period_us, corner):
    widest = _Widest()
    spindle = _load_checked(ROOT / "firmware" / "spindle.py", None, HOT["spindle.py"], widest)
    random.seed(3)
    n = 5
    encoder = spindle.SpindleEncoder(n, _corner(corner), period_us)
    sink = _Sink()
    rng = random.Random(4)
    tick = 0
    for k in range(400 if period_us < 100_000 else 12):  # 1 Hz: ~1000 spikes a sample
        # lengths from far past the clamps to either side, jumping: the largest velocities
        lengths = [rng.choice((-(2**20), -8192, 8192, 2**20, rng.randint(-9000, 9000)))
                   for _ in range(n)]  # fmt: skip
        present = bytearray(rng.random() > 0.05 for _ in range(n))
        encoder.update(lengths, present)
        encoder.emit(array("i", [tick, k % 1000, 1000, period_us]), sink)
        tick += period_us // 1000
    assert widest.value < SMALL_INT, widest.value
    if corner in ("high", "slow"):
        assert sink.spikes > 0


@pytest.mark.parametrize("rate_mhz", [1_000, 149_999, 150_000, 416_666])
def test_schedule_and_window_ring_arithmetic_stays_small(micropython_stub, monkeypatch, rate_mhz):
    # MicroPython's tick functions, on a 2**30 wrap as on the ESP32
    monkeypatch.setattr(time, "ticks_us", lambda: 0, raising=False)
    monkeypatch.setattr(time, "ticks_add", lambda t, d: (t + d) & (2**30 - 1), raising=False)
    widest = _Widest()
    firmware = ROOT / "firmware"
    schedule = _load_checked(firmware / "schedule.py", None, ("advance",), widest)
    windows = _load_checked(firmware / "windows.py", None, ("add_spikes", "flush_before"), widest)
    s = schedule.Schedule(rate_mhz, 1000)

    class Sender:
        def send_spikes(self, t0, window):
            pass

    depth = 1_000_000_000 // rate_mhz // 20_000 + 2  # as the firmware sizes it
    ring = windows.WindowRing(10, 20, depth, Sender())
    neurons = bytearray(range(10))
    for _ in range(3000 if rate_mhz > 1000 else 30):
        slot = s.slot
        ticks = array("i", [slot[0] + (slot[1] + slot[3] * k // 10) // 1000 for k in range(10)])
        ring.add_spikes(neurons, ticks, 10)
        ring.flush_before(slot[4])
        s.advance()
    assert widest.value < SMALL_INT, widest.value
    assert ring.spikes > 0


def test_protocol_hot_path_arithmetic_stays_small():
    widest = _Widest()
    package = ROOT / "shared_protocol"
    mods = {name: _load_checked(package / name, "shared_protocol", funcs, widest)
            for name, funcs in HOT.items() if name != "spindle.py"}  # fmt: skip
    sender = mods["sender.py"]
    rng = random.Random(5)
    for window in (1, 20, 256):
        n = sender.spikes.max_neurons_per_frame(window) if window > 1 else 64
        win = sender.SpikeWindow(n, window)
        for neuron in range(n):
            for t in range(window):
                if rng.random() < (1.0 if neuron == 0 else 0.3):  # one neuron saturated
                    win.add(neuron, t)
        buf = bytearray(600)
        end = mods["spikes.py"].encode_into(
            buf, 2, 0xFFFF, win.counts, win.positions, window, window, n, 0, n
        )
        crc = mods["crc16.py"].crc16(buf, 0, end)
        wire = bytearray(700)
        mods["cobs.py"].encode_into(buf, end + 2, wire)
        assert crc == shared_protocol.crc16.crc16(buf, 0, end)
    assert widest.value < SMALL_INT, widest.value


def test_the_checker_sees_a_large_product():
    widest = _Widest()
    tree = _CheckArithmetic({"f"}).visit(ast.parse("def f(a):\n    a *= 3\n    return a << 31"))
    namespace = {"_seen": widest}
    exec(compile(ast.fix_missing_locations(tree), "<test>", "exec"), namespace)
    namespace["f"](2)
    assert widest.value == 6 << 31
    assert array("i", [0])  # the firmware's arrays are plain CPython arrays here
