"""Firmware benchmark: the sample step of five sensors in the MicroPython unix port, and
two estimates of what it costs an ESP32 at 240 MHz, at 150 Hz and at the fastest rate the
firmware accepts.

The unmodified firmware's step (I2C through the real drivers against an instant fake bus,
spindle encoder, spike windows, framing) is timed over 10,000 samples, the fastest of 5 runs
(the one least disturbed by other load), and the heap weighed over all 5.
The fake bus is Python where the board's machine.I2C is C; its own cost is measured alone
and taken out. Both estimates add the I2C time on the wire, which the fake bus does not
spend: the drivers' bus clocks at the configured clock (the firmware's Device.bus_us).

- pystone (timed): the firmware's unix-port time x (this machine's pystone_lowmem score in
  the unix port, the best of 5 runs / an ESP32's at 240 MHz: 1014 to 1602 pystones/s with
  MicroPython 1.12-1.13, micropython/micropython issue #6565). It moves with this machine's
  load; the fastest of 5 runs, for both, damps that.
- instructions (counted, valgrind): the instructions the step executes in the unix port,
  split by where they run. The interpreter's own code (VM and runtime) is converted at the
  ESP32's cycles per pystone over the unix port's instructions per pystone (the same
  published scores, but counted, not timed); machine code that MicroPython emitted for
  @native and @viper functions at 1 to 2 ESP32 cycles per instruction (an in-order core
  that issues one instruction a cycle, and viper emitting up to twice as many Xtensa as
  x86-64 instructions: an assumption, stated as one). It does not move with the load.

Neither models the ESP-IDF I2C driver's own time per transfer, Wi-Fi, or flash cache
misses outside the pystone reference; the firmware's STATUS counts the samples a real board
misses.
"""

import io
import json
import tarfile
import tempfile
import time
import urllib.request
from pathlib import Path

from ..board import micropython_port
from ..board.firmware_bundle import FIRMWARE
from . import instructions

NAME = "firmware"
HELP = "cost of the firmware's sample step in the MicroPython unix port, and for an ESP32"

_SCRIPT = Path(__file__).with_name("micropython_firmware.py")
PYSTONE_RELEASE = "https://pypi.org/pypi/micropython-pystone-lowmem/json"  # 3.4.2-4
PYSTONE_LOOPS = 50_000  # the default 500 take 2 ms here: too short to time
PYSTONE_REPEATS = 5
ESP32_PYSTONES = (1014, 1602)  # ESP32 @ 240 MHz, pystone_lowmem (micropython issue #6565)
ESP32_HZ = 240_000_000
EMITTED_CYCLES_PER_INSTRUCTION = (1.0, 2.0)
BUDGET = 0.30  # of the 150 Hz period: the headroom goal
PERIOD_150_US = 1e6 / 150


def add_arguments(parser):
    parser.add_argument("--samples", type=int, default=10_000, help="sample steps (10000)")
    parser.add_argument("--no-count", action="store_true",
                        help="skip the instruction counts (valgrind; about a minute)")  # fmt: skip


def _fetch_pystone(script):
    """micropython-lib's pystone_lowmem from its PyPI release (an sdist pip cannot install)."""
    with urllib.request.urlopen(PYSTONE_RELEASE, timeout=30) as reply:
        release = json.load(reply)
    url = next(f["url"] for f in release["urls"] if f["url"].endswith(".tar.gz"))
    with urllib.request.urlopen(url, timeout=30) as reply:
        archive = io.BytesIO(reply.read())
    with tarfile.open(fileobj=archive) as tar:
        member = next(m for m in tar.getmembers() if m.name.endswith("pystone_lowmem.py"))
        script.write_bytes(tar.extractfile(member).read())


def _pystone_runner(loops):
    """A script running pystone_lowmem for `loops` loops, or None when pystone cannot be had."""
    script = Path.home() / ".cache" / "neurohand" / "pystone_lowmem.py"
    if not script.exists():
        script.parent.mkdir(parents=True, exist_ok=True)
        try:
            _fetch_pystone(script)
        except (OSError, ValueError, KeyError, StopIteration, tarfile.TarError):
            return None
    runner = script.with_name("run_pystone_%d.py" % loops)
    runner.write_text("import pystone_lowmem\npystone_lowmem.main(%d)\n" % loops)
    return runner


def _unix_pystones(repeats=PYSTONE_REPEATS):
    """pystone_lowmem's best score of `repeats` runs in this machine's unix port (the run
    least disturbed by other load, as the firmware's timing is), or None when pystone
    cannot be had."""
    runner = _pystone_runner(PYSTONE_LOOPS)
    if runner is None:
        return None
    scores = []
    for _ in range(repeats):
        proc = micropython_port.run_script(runner, extra_path=[runner.parent])
        for line in proc.stdout.splitlines():
            if "pystones/second" in line:
                scores.append(float(line.split("at")[-1].split()[0]))
    return max(scores) if scores else None


def _pystone_instructions():
    """Unix-port instructions per pystone loop, or None."""
    if _pystone_runner(2000) is None:
        return None

    def run(loops, wrapper=()):
        runner = _pystone_runner(loops)
        micropython_port.run_script(runner, extra_path=[runner.parent], wrapper=wrapper)

    return instructions.per_iteration(run, lambda n: (n,), 2000, 12000)[0]


def run_on_board(script, *args, wrapper=()):
    """Run a MicroPython script on the simulated board in the unix port (the firmware, the
    board's machine module and this benchmark's script importable), under wrapper if given;
    returns the JSON of the last line it prints."""
    # the simulated board is hil_sim's, which itself imports neurohand: imported here, when
    # the benchmark runs, so that neurohand never needs hil_sim to import
    import hil_sim
    from hil_sim.faults import FaultPlan
    from hil_sim.run import write_world

    target = Path(hil_sim.__file__).resolve().parent / "target"
    with tempfile.TemporaryDirectory(prefix="neurohand-bench-") as tmp:
        work = Path(tmp)
        world = write_world(work, "/dev/null", FaultPlan(), 60, 1, 0, time.monotonic_ns() // 1000)
        proc = micropython_port.run_script(
            script, *args,
            extra_path=[target, FIRMWARE, work, _SCRIPT.parent],
            env={"HIL_WORLD": str(world), "HIL_BOOT": "0"}, cwd=work, wrapper=wrapper,
        )  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError("firmware benchmark failed: " + (proc.stderr or proc.stdout)[-800:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def device_script(mode, samples, rate_mhz, wrapper=()):
    """micropython_firmware.py's `mode` (time, digest, steps or bus) on the simulated board."""
    return run_on_board(_SCRIPT, mode, samples, rate_mhz, wrapper=wrapper)


def _counted(rate_mhz):
    """Unix-port instructions per sample step of the firmware alone, as (all, emitted)."""

    def run(mode, n, wrapper=()):
        device_script(mode, n, rate_mhz, wrapper=wrapper)

    steps = instructions.per_iteration(run, lambda n: ("steps", n), 200, 1200)
    bus = instructions.per_iteration(run, lambda n: ("bus", n), 200, 1200)
    return steps[0] - bus[0], steps[1] - bus[1]


def _estimates(result, pystones, pystone_instructions, counted):
    firmware_us = result["us_per_sample"] - result["fake_bus_us_per_sample"]
    bus_us = result["bus_us"]
    out = {
        "us_per_sample_unix_port": round(result["us_per_sample"], 1),
        "fake_bus_us_per_sample": round(result["fake_bus_us_per_sample"], 1),
        "firmware_us_per_sample_unix_port": round(firmware_us, 1),
        "heap_growth_bytes": result["heap_growth_bytes"],
        "allocated_bytes_per_sample": result["allocated_bytes_per_sample"],
        "spikes_per_sample": round(
            result["spikes"] / (result["samples"] * result["repeats"] + 1200), 2
        ),
        "i2c_wire_us_per_sample": bus_us,
        "sample_period_us": round(1e9 / result["rate_mhz"], 1),
    }
    estimates = []
    if pystones:
        factors = [pystones / p for p in reversed(ESP32_PYSTONES)]
        out["esp32_factor"] = [round(f, 1) for f in factors]
        out["esp32_estimate_pystone_us"] = [round(firmware_us * f + bus_us) for f in factors]
        estimates += out["esp32_estimate_pystone_us"]
    if counted is not None and pystone_instructions:
        total, emitted = counted
        out["instructions_per_sample"] = {"all": round(total), "emitted_code": round(emitted)}
        cycles_per_pystone = [ESP32_HZ / p for p in reversed(ESP32_PYSTONES)]
        cycles = [
            (total - emitted) * c / pystone_instructions + emitted * e
            for c, e in zip(cycles_per_pystone, EMITTED_CYCLES_PER_INSTRUCTION)
        ]
        out["esp32_estimate_instructions_us"] = [round(c / ESP32_HZ * 1e6 + bus_us) for c in cycles]
        estimates += out["esp32_estimate_instructions_us"]
    if estimates:
        out["esp32_estimate_spread_us"] = [min(estimates), max(estimates)]
        out["esp32_load_of_150hz_period"] = [
            round(e / PERIOD_150_US, 3) for e in (min(estimates), max(estimates))
        ]
        out["esp32_load_of_own_period"] = [
            round(e / out["sample_period_us"], 3) for e in (min(estimates), max(estimates))
        ]
        out["within_budget"] = max(estimates) <= BUDGET * PERIOD_150_US
        # The firmware refuses a rate whose slot its measured steps fill past this share.
        share = result["step_share_percent"] / 100
        out["esp32_fastest_rate_hz"] = [
            round(min(result["max_rate_mhz"] / 1000, share * 1e6 / e), 1)
            for e in (max(estimates), min(estimates))
        ]
    return out


def run(args):
    if micropython_port.find_micropython() is None:
        raise FileNotFoundError("micropython not found; " + micropython_port.INSTALL_HINT)
    if args.samples < 1:
        raise ValueError("--samples must be at least 1")
    first = device_script("time", args.samples, 150_000)
    rates = [150_000, first["max_rate_mhz"]]
    results = [first, device_script("time", args.samples, rates[1])]
    pystones = _unix_pystones()
    count = not args.no_count and instructions.available()
    pystone_instructions = _pystone_instructions() if count else None
    out = {
        "samples": args.samples,
        "unix_port_pystones": pystones,
        "esp32_pystones": list(ESP32_PYSTONES),
        "pystone_instructions_unix_port": pystone_instructions and round(pystone_instructions),
        "budget_us": round(BUDGET * PERIOD_150_US),
        "rates": {},
    }
    if not count and not args.no_count:
        out["instructions_skipped"] = instructions.VALGRIND_HINT
    for rate, result in zip(rates, results):
        counted = _counted(rate) if count else None
        key = "%g Hz" % (rate / 1000)
        out["rates"][key] = _estimates(result, pystones, pystone_instructions, counted)
    out["esp32_estimate_method"] = __doc__.split("\n\n", 2)[2].strip()
    return out
