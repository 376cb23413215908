"""Firmware benchmark: the 150 Hz sample step of five sensors in the MicroPython unix port.

Times the unmodified firmware's step (I2C through the real drivers against an instant fake
bus, spindle encoder, spike windows, framing) over 10,000 samples, weighs the heap, and
estimates the ESP32's cost. The estimate takes the unix-port time less the fake bus's own
(Python) time, scales it by the ratio of the
pystone_lowmem scores of this machine's unix port and of an ESP32 at 240 MHz (1014 to 1602
pystones/s with MicroPython 1.12-1.13, micropython/micropython issue #6565), and adds the
I2C wire time at the configured clock, which the fake bus does not spend.
"""

import io
import json
import tarfile
import tempfile
import time
import urllib.request
from pathlib import Path

import hil_sim
from hil_sim.faults import FaultPlan
from hil_sim.run import write_world

from .. import micropython_port
from ..firmware_bundle import FIRMWARE

NAME = "firmware"
HELP = "cost of the firmware's sample step in the MicroPython unix port, and for an ESP32"

TARGET = Path(hil_sim.__file__).resolve().parent / "target"
_SCRIPT = Path(__file__).with_name("micropython_firmware.py")
PYSTONE_RELEASE = "https://pypi.org/pypi/micropython-pystone-lowmem/json"  # 3.4.2-4
PYSTONE_LOOPS = 50_000  # the default 500 take 2 ms here: too short to time
ESP32_PYSTONES = (1014, 1602)  # ESP32 @ 240 MHz, pystone_lowmem (micropython issue #6565)
I2C_HZ = 400_000
# Bits on the wire per sample and sensor: a mux select (address + 1 byte) and two 3-byte
# sensor reads (address + 3 bytes), 9 bits per byte (ACK), plus start/stop.
I2C_BITS_PER_SENSOR = (2 * 9 + 2) + 2 * (4 * 9 + 2)


def add_arguments(parser):
    parser.add_argument("--samples", type=int, default=10_000, help="sample steps (10000)")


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


def _unix_pystones():
    """pystone_lowmem's score in this machine's unix port, or None when it cannot be had."""
    script = Path.home() / ".cache" / "neurohand" / "pystone_lowmem.py"
    if not script.exists():
        script.parent.mkdir(parents=True, exist_ok=True)
        try:
            _fetch_pystone(script)
        except (OSError, ValueError, KeyError, StopIteration, tarfile.TarError):
            return None
    runner = script.with_name("run_pystone.py")
    runner.write_text("import pystone_lowmem\npystone_lowmem.main(%d)\n" % PYSTONE_LOOPS)
    proc = micropython_port.run_script(runner, extra_path=[script.parent])
    for line in proc.stdout.splitlines():
        if "pystones/second" in line:
            return float(line.split("at")[-1].split()[0])
    return None


def run_on_board(script, *args):
    """Run a MicroPython script on the simulated board in the unix port (the firmware, the
    board's machine module and this benchmark's script importable); returns the JSON of the
    last line it prints."""
    with tempfile.TemporaryDirectory(prefix="neurohand-bench-") as tmp:
        work = Path(tmp)
        world = write_world(work, "/dev/null", FaultPlan(), 60, 1, 0, time.monotonic_ns() // 1000)
        proc = micropython_port.run_script(
            script, *args,
            extra_path=[TARGET, FIRMWARE, work, _SCRIPT.parent],
            env={"HIL_WORLD": str(world), "HIL_BOOT": "0"}, cwd=work,
        )  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError("firmware benchmark failed: " + (proc.stderr or proc.stdout)[-800:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def device_script(mode, samples, rate_mhz):
    """micropython_firmware.py's `mode` (time, digest, steps or bus) on the simulated board."""
    return run_on_board(_SCRIPT, mode, samples, rate_mhz)


def run(args):
    if micropython_port.find_micropython() is None:
        raise FileNotFoundError("micropython not found; " + micropython_port.INSTALL_HINT)
    result = device_script("time", args.samples, 150_000)
    pystones = _unix_pystones()
    firmware_us = result["us_per_sample"] - result["fake_bus_us_per_sample"]
    wire_us = 5 * I2C_BITS_PER_SENSOR / I2C_HZ * 1e6
    out = {
        "us_per_sample_unix_port": round(result["us_per_sample"], 1),
        "fake_bus_us_per_sample": round(result["fake_bus_us_per_sample"], 1),
        "firmware_us_per_sample_unix_port": round(firmware_us, 1),
        "samples": result["samples"],
        "heap_growth_bytes": result["heap_growth_bytes"],
        "allocated_bytes_per_sample": result["allocated_bytes_per_sample"],
        "spikes_per_sample": round(result["spikes"] / (result["samples"] + 1200), 2),
        "unix_port_pystones": pystones,
        "esp32_pystones": list(ESP32_PYSTONES),
        "i2c_wire_us_per_sample": round(wire_us, 1),
        "sample_period_us": round(1e6 / 150, 1),
    }
    if pystones:
        lo, hi = (pystones / p for p in reversed(ESP32_PYSTONES))
        out["esp32_factor"] = [round(lo, 1), round(hi, 1)]
        cpu = [firmware_us * f for f in (lo, hi)]
        out["esp32_estimate_us_per_sample"] = [round(c + wire_us) for c in cpu]
        out["esp32_estimate_load"] = [round((c + wire_us) * 150 / 1e6, 3) for c in cpu]
    out["esp32_estimate_method"] = (
        "(unix-port time - fake bus time) x (unix-port pystones / ESP32 pystones) "
        "+ I2C wire time at 400 kHz; "
        "ESP32 pystones from micropython/micropython#6565 (ESP32 at 240 MHz)"
    )
    return out
