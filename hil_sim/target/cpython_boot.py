"""Run the unmodified firmware under CPython (`neurohand hil --interpreter cpython`).

CPython lacks what MicroPython provides built in: the `micropython` module, the ticks
functions of `time`, sys.print_exception. This installs them (the same drifting, 2**30-
wrapping clock as time.py) and then runs firmware/main.py.
Usage: python cpython_boot.py FIRMWARE_DIR
"""

import json
import os
import runpy
import sys
import time
import traceback

_PERIOD = 1 << 30
_MASK = _PERIOD - 1
_HALF = _PERIOD >> 1


def _install_clock(spec):
    ppm = int(round(spec.get("drift_ppm", 0)))
    start_us = spec.get("device_clock_start_us", _PERIOD - 3_000_000)
    boot_true_us = time.monotonic_ns() // 1000
    with open("clock-%s.json" % os.getenv("HIL_BOOT", "0"), "w") as f:
        json.dump({"boot_true_us": boot_true_us, "start_us": start_us, "drift_ppm": ppm}, f)

    def device_us():
        elapsed = time.monotonic_ns() // 1000 - boot_true_us
        return start_us + elapsed + elapsed * ppm // 1_000_000

    def sleep_us(us):
        if us > 0:
            time.sleep((us - us * ppm // 1_000_000) / 1e6)

    time.true_us = lambda: time.monotonic_ns() // 1000
    time.ticks_us = lambda: device_us() & _MASK
    time.ticks_ms = lambda: (device_us() // 1000) & _MASK
    time.ticks_cpu = time.ticks_us
    time.ticks_add = lambda t, d: (t + d) & _MASK
    time.ticks_diff = lambda a, b: ((a - b + _HALF) & _MASK) - _HALF
    time.sleep_us = sleep_us
    time.sleep_ms = lambda ms: sleep_us(ms * 1000)


def _install_micropython():
    from shared_protocol import compat

    module = compat.install()
    module.kbd_intr = staticmethod(lambda char: None)  # the console link's Ctrl-C switch
    sys.print_exception = lambda error, file=sys.stderr: traceback.print_exception(
        type(error), error, error.__traceback__, file=file
    )


def main():
    firmware = sys.argv[1]
    with open(os.environ["HIL_WORLD"]) as f:
        spec = json.load(f)
    _install_clock(spec)
    _install_micropython()
    sys.argv = [os.path.join(firmware, "main.py")]
    runpy.run_path(sys.argv[0], run_name="__main__")


if __name__ == "__main__":
    main()
