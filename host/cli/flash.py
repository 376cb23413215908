"""neurohand flash --port PORT: compile the firmware and deploy it to the hand's ESP32."""

import subprocess
import tempfile
from pathlib import Path

from ..board.firmware_bundle import build_bundle, deploy_command
from . import summary
from .common import CliError


def register(subparsers):
    p = subparsers.add_parser(
        "flash",
        help=summary("flash"),
        description="Compile firmware/ and shared_protocol/ for the ESP32 (mpy-cross, native "
        "code for Xtensa), copy them to the board with mpremote, and reset it. MicroPython "
        "itself must be on the board already (see the README: esptool).",
    )
    p.add_argument("--port", help="serial port of the board, e.g. /dev/ttyUSB0")
    p.add_argument(
        "--dry-run", action="store_true", help="build the bundle and list it; touch no device"
    )
    p.add_argument("--out", metavar="DIR", help="keep the bundle in DIR")
    p.set_defaults(func=run)


def run(args):
    if not args.dry_run and not args.port:
        raise CliError("--port is required (or use --dry-run)")
    with tempfile.TemporaryDirectory(prefix="neurohand-bundle-") as tmp:
        bundle = Path(args.out) if args.out else Path(tmp)
        try:
            bundle.mkdir(parents=True, exist_ok=True)
            files = build_bundle(bundle)
            command = deploy_command(args.port or "PORT", bundle)
        except (FileNotFoundError, RuntimeError, OSError) as error:
            raise CliError(str(error)) from None
        total = 0
        for f in files:
            size = (bundle / f).stat().st_size
            total += size
            print("%7d  %s" % (size, f.as_posix()))
        print("%7d  bytes in %d files" % (total, len(files)))
        if args.dry_run:
            print("would run (in %s): %s" % (bundle, " ".join(command)))
            return 0
        proc = subprocess.run(command, cwd=bundle)
        if proc.returncode != 0:
            raise CliError(
                "mpremote failed (exit %d); is the board on %s?" % (proc.returncode, args.port)
            )
        print("flashed and reset the board on %s" % args.port)
    return 0
