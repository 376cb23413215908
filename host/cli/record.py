"""neurohand record (--sim | --esp32 PORT --optoforce PORT --skin ADDR) --out DIR --label
OBJECT[:POSE]: record labelled grasps into a dataset folder. Trials are found in the grip as
`neurohand run` finds them; each is written, with the manifest, the moment it ends, so
killing the recorder (even with SIGKILL) loses at most the trial in progress. A folder with a
dataset already in it is added to. --sim grasps the labelled object on the simulated hand.
--stretch-calibration gives the board's calibration.json (`mpremote cp :calibration.json .`),
which goes into every trial's meta, so training encodes the stretch as the board does live."""

import sys

from ..dataset import DatasetError
from ..layout import FINGERTIP_RATE_HZ
from ..live.recorder import Recorder, check_output, load_board_calibration, parse_label
from ..sensors.optoforce import SPEED_333_HZ, rate_hz
from . import summary
from .common import CliError, cannot_write, check_positive
from .run import Printer, add_source_arguments, check_sources, run_live


def register(subparsers):
    p = subparsers.add_parser("record", help=summary("record"),
                              description=__doc__)  # fmt: skip
    add_source_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="the dataset folder")
    p.add_argument("--label", required=True, metavar="OBJECT[:POSE]")
    p.add_argument("--trials", type=int, help="stop after this many trials (default: Ctrl-C)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--seed", type=int, default=5, help="--sim: which grasps")
    p.add_argument("--stretch-calibration", metavar="FILE",
                   help="the board's calibration.json (the real hand; without it the trials "
                   "assume the simulated hand's 0-13 mm)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print events as JSON lines")
    p.set_defaults(func=run)


def run(args):
    try:
        labels = parse_label(args.label)
    except ValueError as error:
        raise CliError(str(error)) from None
    if args.trials is not None and args.trials < 1:
        raise CliError("--trials must be >= 1")
    if args.duration is not None:
        check_positive("--duration", args.duration)
    calibration = _board_calibration(args)
    check_sources(args)
    try:
        check_output(args.out)
    except DatasetError as error:
        raise CliError(str(error)) from None
    tip_rate = FINGERTIP_RATE_HZ if args.sim else rate_hz(SPEED_333_HZ)
    recorder = Recorder(args.out, args.label, tip_rate, stretch_calibration=calibration)
    printer = Printer(args.json)

    def on_event(kind, info):
        recorder.on_event(kind, info)
        if kind == "final" and recorder.written:
            info["file"] = recorder.written[-1]
        printer(kind, info)

    def done():
        return args.trials is not None and len(recorder.written) >= args.trials

    try:
        if not args.sim:
            ports = {"esp32": args.esp32, "optoforce": args.optoforce, "skin": args.skin}
            run_live(None, None, ports, args.duration, on_event, stop=done,
                     taps=[recorder.tap])  # fmt: skip
        else:
            _record_sim(args, labels, on_event, done, recorder)
    except OSError as error:
        raise cannot_write(args.out, error) from None
    if not args.json:
        print("%d trials recorded into %s" % (len(recorder.written), args.out))
    _warn_calibration(args, recorder)
    return 0


def _board_calibration(args):
    """The board's stretch calibration of --stretch-calibration (None without it)."""
    if args.stretch_calibration is None:
        return None
    if args.sim:
        raise CliError("--stretch-calibration is for the real hand (the simulated one's is known)")
    try:
        return load_board_calibration(args.stretch_calibration)
    except ValueError as error:
        raise CliError(str(error)) from None


def _warn_calibration(args, recorder):
    """On stderr: stretch recorded from the real hand without its calibration, or sensors
    the given file does not name (their trials do not encode until their meta has it)."""
    if args.sim or not recorder.recorded_stretch:
        return
    if args.stretch_calibration is None:
        print("warning: no --stretch-calibration: the trials assume the simulated hand's "
              "0-13 mm stretch (README, Calibration)", file=sys.stderr)  # fmt: skip
    elif recorder.uncalibrated:
        print("warning: %s has no calibration for %s: add [rest, full] for them to the "
              "trials' stretch_calibration_mm" % (args.stretch_calibration,
              ", ".join(recorder.uncalibrated)), file=sys.stderr)  # fmt: skip


def _record_sim(args, labels, on_event, done, recorder):
    from hil_sim.live_hand import STRETCH_FULL_MM, SimulatedHand
    from hil_sim.live_run import SimulatedHandLink

    from ..dataset.labels import OBJECTS, POSES

    if labels["object"] not in OBJECTS or (labels["pose"] or POSES[0]) not in POSES:
        raise CliError(
            "the simulated hand grasps %s, in the poses %s; not %r (a real hand "
            "records any label)" % (", ".join(OBJECTS), ", ".join(POSES), args.label)
        )
    try:
        hand = SimulatedHand.of(labels["object"], labels["pose"], args.trials or 3, args.seed)
    except (ValueError, KeyError) as error:
        raise CliError("cannot simulate %s: %s" % (args.label, error)) from None
    recorder.meta["stretch_calibration_mm"] = [0.0, STRETCH_FULL_MM]
    with SimulatedHandLink(hand, seed=args.seed) as link:
        duration = args.duration if args.duration is not None else hand.duration_s + 1.0
        run_live(None, None, link.ports, duration, on_event, stop=done, taps=[recorder.tap])
