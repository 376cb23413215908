"""neurohand run (--sim | --esp32 PORT --optoforce PORT --skin ADDR) --model MODEL: the hand
live. Every source is read concurrently and encoded as it arrives; trials (grasp to release)
are found in the fingertip grip; the spiking classifier decides as each trial unfolds
(printed every half second) and gives its final decision at the release. --sim plays fresh
simulated grasps in real time through the real firmware in the MicroPython unix port and the
emulated DAQ and skin. A status line every 2 s shows each source; a source that dies is
reported and the others go on. Ctrl-C ends it with a summary."""

import json
import os
import sys

from ..layout import LIVE_SOURCES
from ..link.serial_link import PortError
from ..live.runner import LiveRunner
from ..live.segmenter import Segmenter, SegmenterParams
from ..live.sources import open_sources
from ..training import modelfile
from . import summary
from .common import CliError, check_positive


def register(subparsers):
    p = subparsers.add_parser("run", help=summary("run"),
                              description=__doc__)  # fmt: skip
    add_source_arguments(p)
    p.add_argument("--model", required=True, metavar="MODEL", help="a spiking model file")
    p.add_argument(
        "--duration",
        type=float,
        help="seconds to run (default: until Ctrl-C; --sim: until its trials are done)",
    )
    p.add_argument("--trials", type=int, default=6, help="--sim: grasps to play (6)")
    p.add_argument("--seed", type=int, default=7, help="--sim: which grasps")
    p.add_argument("--faults", default="", help="--sim: faults, as neurohand hil --faults")
    p.add_argument(
        "--grip-on", type=float, default=SegmenterParams.on, help="N of grip that starts a trial"
    )
    p.add_argument(
        "--grip-off",
        type=float,
        default=SegmenterParams.off,
        help="N of grip below which the release counts",
    )
    add_policy_argument(p)
    p.add_argument("--fallback", action="append", default=[], metavar="SOURCE=MODEL",
                   help="a model trained without a source's channels (skin or optoforce; "
                        "`train --sensors no-skin`), which classifies once that source is "
                        "lost; repeatable")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print events as JSON lines")
    p.set_defaults(func=run)


FALLBACK_SOURCES = tuple(LIVE_SOURCES)


def parse_fallbacks(specs):
    """{source: path} of --fallback SOURCE=MODEL arguments."""
    out = {}
    for spec in specs:
        source, _, path = spec.partition("=")
        if source not in FALLBACK_SOURCES or not path:
            raise CliError("--fallback takes SOURCE=MODEL with SOURCE one of %s, not %r"
                           % (", ".join(FALLBACK_SOURCES), spec))  # fmt: skip
        out[source] = path
    return out


def load_fallbacks(paths, model):
    """{source: (model, classifier)} of parse_fallbacks' paths, each classifying the main
    model's classes."""
    out = {}
    for source, path in paths.items():
        out[source] = load_live_model(path)
        if list(out[source][0]["classes"]) != list(model["classes"]):
            raise CliError("%s classifies other classes than the main model" % path)
    return out


def add_policy_argument(p):
    """The decision policy: at the release (default), or as soon as the confidence reaches P."""
    p.add_argument("--confidence", type=float, default=None, metavar="P",
                   help="decide a trial as soon as its calibrated confidence reaches P "
                        "(0 < P <= 1); default: at the release")  # fmt: skip


def check_policy(args):
    if args.confidence is not None and not 0 < args.confidence <= 1:
        raise CliError("--confidence must be in (0, 1]")


def add_source_arguments(p):
    """--sim or the hand's ports: what run and record share."""
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--sim", action="store_true", help="the simulated hand, in real time")
    where.add_argument("--esp32", metavar="PORT", help="the ESP32's serial port")
    p.add_argument("--optoforce", metavar="PORT", help="the OptoForce DAQ's serial port")
    p.add_argument(
        "--skin",
        metavar="ADDR",
        help="the skin adapter: a serial port or udp:HOST:PORT to listen on",
    )


def check_sources(args):
    """Before anything starts: the simulated hand needs the MicroPython unix port; the real
    one needs the DAQ (trials are found in the fingertip grip) and existing port paths."""
    from ..board import micropython_port

    if args.sim:
        if micropython_port.find_micropython() is None:
            raise CliError("micropython not found: " + micropython_port.INSTALL_HINT)
        return
    if not args.optoforce:
        raise CliError("--optoforce is needed: trials are found in the fingertips' grip")
    if args.esp32.startswith("/") and not os.path.exists(args.esp32):
        raise CliError("no ESP32 port %s (is the board plugged in?)" % args.esp32)


def load_live_model(path):
    try:
        model, classifier = modelfile.load(path)
    except modelfile.ModelFileError as error:
        raise CliError(str(error)) from None
    if model["model"] != "snn":
        raise CliError("%s is a %s model: running live needs a spiking model"
                       % (path, model["model"]))  # fmt: skip
    if model["inputs"].get("input") != "spikes":
        raise CliError("%s was trained on a spike-tensor file's channels; live input needs a "
                       "model trained on a dataset of this hand" % path)  # fmt: skip
    return model, classifier


class Printer:
    """Formats the runner's events as lines (or JSON lines); knows the truth in --sim."""

    def __init__(self, as_json=False, truth=None, out=None):
        self.as_json, self.truth = as_json, truth
        self.out = out if out is not None else sys.stdout

    def __call__(self, kind, info):
        if self.truth is not None and kind == "final":
            info["true"] = self.truth(info)
        if self.as_json:
            self.out.write(json.dumps(dict(info, event=kind), default=float) + "\n")
        else:
            line = self._line(kind, info)
            if line:
                self.out.write(line + "\n")
        self.out.flush()

    def _line(self, kind, i):
        if kind == "start":
            return "%7.2f s  trial %d: grasp (window from %.2f s)" % (
                i["onset_s"],
                i["index"] + 1,
                i["window_start_s"],
            )
        if kind == "decision" and i["decision"] is None:
            return None
        if kind == "decision":
            return "%7.2f s  trial %d: %-28s %.2f (%d output spikes)" % (
                i["t"],
                i["index"] + 1,
                i["decision"],
                i["confidence"],
                i["output_spikes"],
            )
        if kind == "final" and i["decision"] is None:
            return "%7.2f s  trial %d: released%s" % (
                i["t"],
                i["index"] + 1,
                " -> " + i["file"] if i.get("file") else "",
            )
        if kind == "early":
            e = i["early"]
            return "%7.2f s  trial %d DECIDED: %s (confidence %.2f reached)" % (
                e["t"], i["index"] + 1, e["decision"], e["confidence"])  # fmt: skip
        if kind == "final":
            mark = ""
            if "true" in i:
                mark = "  true %s %s" % (i["true"], "OK" if i["true"] == i["decision"] else "X")
            return "%7.2f s  trial %d FINAL: %s (%.2f), %.0f ms after release%s" % (
                i["t"],
                i["index"] + 1,
                i["decision"],
                i["confidence"],
                i["decision_latency_ms"],
                mark,
            )
        if kind == "cancel":
            return "%7.2f s  (a touch, not a grasp)" % i["t"]
        if kind == "source-lost":
            return "%7.2f s  %s LOST: reported, going on without it" % (i["t"], i["source"])
        if kind == "fallback":
            return "%7.2f s  the model trained without the %s classifies from here%s" % (
                i["t"], i["source"], "; the grasp in progress is judged by both models"
                if i.get("in_progress") else "")  # fmt: skip
        if kind == "status":
            parts = []
            for name in ("esp32", "optoforce", "skin"):
                if name in i:
                    s = i[name]
                    extra = ""
                    if name == "esp32":
                        extra = " crc %d lost %d resets %d%s%s" % (
                            s.get("crc_errors", 0),
                            s.get("frames_lost", 0),
                            s["resets"],
                            " missed %d samples" % s["missed_samples"]
                            if s.get("missed_samples")
                            else "",
                            " faulted " + ",".join(s["faulted"]) if s["faulted"] else "",
                        )
                    parts.append("%s %.0f/s%s%s" % (name, s["rate_hz"], extra,
                                                    " LOST" if s["lost"] else ""))  # fmt: skip
            return "%7.2f s  status: %s" % (i["t"], "; ".join(parts))
        return None


def run_live(model, classifier, ports, duration_s, printer, grip=None, stop=None, taps=(),
             early_confidence=None, fallbacks=None):  # fmt: skip
    """A LiveRunner on the given ports for duration_s (or until stop()); taps get every
    sample (runner.taps); early_confidence: the decision policy, fallbacks: the lost
    sources' models (runner.py); returns (runner, trials)."""
    params = SegmenterParams() if grip is None else SegmenterParams(on=grip[0], off=grip[1])
    try:
        segmenter = Segmenter(params)
        runner = LiveRunner(model, classifier, segmenter=segmenter, on_event=printer,
                            early_confidence=early_confidence, fallbacks=fallbacks)  # fmt: skip
    except ValueError as error:
        raise CliError(str(error)) from None
    if runner.unknown_channels:
        raise CliError("the model's inputs %s are not this hand's neurons"
                       % ", ".join(runner.unknown_channels[:4]))  # fmt: skip
    runner.taps.extend(taps)
    try:
        opened = open_sources(runner, **ports)
    except (PortError, ValueError) as error:
        raise CliError(str(error)) from None
    try:
        trials = runner.run(duration_s, stop)
    except KeyboardInterrupt:
        trials = runner.trials
    finally:
        for source in opened:
            source.close()
    return runner, trials


def run(args):
    if args.duration is not None:
        check_positive("--duration", args.duration)
    fallback_paths = parse_fallbacks(args.fallback)
    model, classifier = load_live_model(args.model)
    fallbacks = load_fallbacks(fallback_paths, model)
    check_sources(args)
    check_policy(args)
    grip = (args.grip_on, args.grip_off)
    if not args.sim:
        ports = {"esp32": args.esp32, "optoforce": args.optoforce, "skin": args.skin}
        runner, trials = run_live(model, classifier, ports, args.duration, Printer(args.json),
                                  grip, early_confidence=args.confidence,
                                  fallbacks=fallbacks)  # fmt: skip
        _summary(trials, args.json)
        return 0
    from hil_sim.live_hand import SimulatedHand
    from hil_sim.live_run import SimulatedHandLink

    if args.trials < 1:
        raise CliError("--trials must be >= 1")
    hand = SimulatedHand.random(args.trials, args.seed)
    try:
        link = SimulatedHandLink(hand, seed=args.seed, faults=args.faults)
    except ValueError as error:
        raise CliError(str(error)) from None
    with link:
        printer = Printer(args.json, truth=sim_truth(hand, link, model))
        duration = args.duration if args.duration is not None else hand.duration_s + 1.0
        runner, trials = run_live(model, classifier, link.ports, duration, printer, grip,
                                  early_confidence=args.confidence,
                                  fallbacks=fallbacks)  # fmt: skip
    _summary(trials, args.json)
    return 0


def decided(trial):
    """The class that decides a finished trial: its early decision, else the final one."""
    return trial["early"]["decision"] if "early" in trial else trial["decision"]


def sim_truth(hand, link, model):
    """info -> the true class name of the scheduled grasp at the trial's onset."""
    key = "object_pose" if model["task"] == "object-pose" else "object"

    def truth(info):
        return hand.truth_at(info["onset_clock_s"] - link.origin_s).get(key)

    return truth


def _summary(trials, as_json):
    judged = [t for t in trials if "true" in t]
    correct = sum(t["true"] == decided(t) for t in judged)
    if as_json:
        return
    print("%d trials%s" % (len(trials), ", %d of %d right" % (correct, len(judged))
                           if judged else ""))  # fmt: skip
