"""neurohand hil: the real firmware on the simulated hand, linked to the host receiver."""

import sys

from hil_sim.run import run_hil

from . import summary
from .common import CliError, check_positive, print_json


def register(subparsers):
    p = subparsers.add_parser(
        "hil",
        help=summary("hil"),
        description="Hardware in the loop without hardware: the unmodified firmware runs in "
        "the MicroPython unix port (or CPython) on simulated I2C chips, its UART a pseudo-"
        "terminal to the host receiver, with faults injected; prints the scorecard.",
    )
    p.add_argument("--duration", type=float, default=60.0, help="seconds (default 60)")
    p.add_argument("--interpreter", choices=("micropython", "cpython"), default="micropython")
    p.add_argument(
        "--faults",
        default="",
        metavar="SPEC",
        help="e.g. ber=1e-4,drop=1e-3,reset_at=10,nack_sensor=3 (see hil_sim/faults.py)",
    )
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--baud", type=int, default=921600)
    p.add_argument("--drift-ppm", type=float, default=25.0, help="simulated crystal error")
    p.add_argument(
        "--record",
        metavar="DIR",
        help="keep the byte streams (device.bin as sent, host.bin as received) and the "
        "device's spike logs in DIR",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args):
    check_positive("--duration", args.duration)
    if args.duration > 24 * 3600:
        raise CliError("--duration is at most a day (%g s)" % (24 * 3600))
    if args.baud < 1200:
        raise CliError("--baud must be at least 1200, not %d" % args.baud)
    if not abs(args.drift_ppm) <= 1000:  # also NaN
        raise CliError("--drift-ppm must be within +-1000 ppm, not %s" % args.drift_ppm)
    try:
        result = run_hil(
            args.duration,
            args.interpreter,
            args.faults,
            args.seed,
            args.baud,
            args.drift_ppm,
            record_dir=args.record,
        )
    except (ValueError, FileNotFoundError) as error:
        raise CliError(str(error)) from None
    if args.json:
        print_json(result)
    else:
        for key, value in result.items():
            print("%-34s %s" % (key, value))
    crashes = result["firmware_crashes"]
    if crashes:  # what the HIL is there to catch: say so, and fail
        boots = sum(c["boots"] for c in crashes)
        last = crashes[-1]["stderr"].strip().splitlines()[-1:] or ["(no output)"]
        print("neurohand hil: the firmware crashed in %d of %d boots; last: %s"
              % (boots, result["device_boots"], last[0]), file=sys.stderr)  # fmt: skip
        return 1
    return 0
