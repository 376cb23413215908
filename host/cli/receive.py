"""neurohand receive --port PORT: the host receiver on its own, for a real board."""

import json
import sys
import time

import numpy as np
import serial

from shared_protocol.constants import AFFERENT_NAMES

from ..link.receiver import DEFAULT_BAUD, Receiver
from . import summary
from .common import CliError


def register(subparsers):
    p = subparsers.add_parser(
        "receive",
        help=summary("receive"),
        description="Handshake with the device, then print a line per second: spike rates per "
        "afferent type, frame and loss counters, device status and clock alignment. Survives "
        "device resets and unplugging. Ctrl-C ends with a summary.",
    )
    p.add_argument("--port", required=True, help="e.g. /dev/ttyUSB0 (or any pyserial URL)")
    p.add_argument("--baud", type=int, default=DEFAULT_BAUD)
    p.add_argument("--record", metavar="LOG", help="append every byte received to LOG")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--json", action="store_true", help="JSON lines instead of text")
    p.set_defaults(func=run)


class _Rates:
    def __init__(self):
        self.counts = {}

    def add(self, batch, hello):
        if hello is None or not len(batch.neuron):
            return
        afferents = np.array([a for _, a in hello.neurons])[batch.neuron]
        for code, n in zip(*np.unique(afferents, return_counts=True)):
            self.counts[int(code)] = self.counts.get(int(code), 0) + int(n)

    def take(self, seconds, hello):
        """Mean rate per neuron of each afferent type over the last `seconds`."""
        out = {}
        if hello is not None:
            per_type = {}
            for _, a in hello.neurons:
                per_type[a] = per_type.get(a, 0) + 1
            for code, n in per_type.items():
                name = AFFERENT_NAMES[code] if code < len(AFFERENT_NAMES) else str(code)
                out[name] = round(self.counts.get(code, 0) / seconds / n, 1)
        self.counts = {}
        return out


def _line(receiver, rates, elapsed):
    c = receiver.counters()
    status = receiver.stats.last_status
    return {
        "t_s": round(elapsed, 1),
        "rate_hz_per_neuron": rates,
        "frames_ok": c["frames_ok"],
        "frames_lost": c["frames_lost"],
        "crc_errors": c["crc_errors"],
        "resyncs": c["resyncs"],
        "resets": c["resets"],
        "disconnects": c["disconnects"],
        "device": None
        if status is None
        else {
            "samples": status.samples,
            "missed_samples": status.missed_samples,
            "spikes": status.spikes,
            "queue_overflows": status.queue_overflows,
        },  # fmt: skip
        "sensors": {name: h for name, h in receiver.stats.sensors.items()},
        "clock_offset_s": receiver.alignment.offset_s,
        "clock_drift_ppm": round(receiver.alignment.drift_ppm, 1),
    }


def _print_text(line):
    rates = " ".join("%s %.1f/s" % kv for kv in line["rate_hz_per_neuron"].items()) or "-"
    faulted = [n for n, (state, _) in line["sensors"].items() if state]
    offset = line["clock_offset_s"]
    device = line["device"]
    missed = "" if device is None else " | device missed %d samples" % device["missed_samples"]
    print(
        "%6.1fs  %s | frames %d lost %d crc %d | resets %d unplugged %d | faulted: %s%s | clock %s"
        % (line["t_s"], rates, line["frames_ok"], line["frames_lost"], line["crc_errors"],
           line["resets"], line["disconnects"], ",".join(faulted) or "none", missed,
           "-" if offset is None else "%+.6f s %+.1f ppm" % (offset, line["clock_drift_ppm"]))
    )  # fmt: skip
    sys.stdout.flush()


def run(args):
    if args.duration is not None and not 0 < args.duration < float("inf"):
        raise CliError("--duration must be a positive number of seconds, not %s" % args.duration)
    try:
        serial.serial_for_url(args.port, baudrate=args.baud, timeout=0).close()
    except (serial.SerialException, OSError, ValueError) as error:
        raise CliError("cannot open %s: %s" % (args.port, error)) from None
    rates = _Rates()
    receiver = None

    def on_batch(batch):
        rates.add(batch, receiver.hello)

    try:
        receiver = Receiver(args.port, args.baud, record=args.record, on_batch=on_batch)
    except OSError as error:
        raise CliError("cannot record to %s: %s" % (args.record, error.strerror)) from None
    start = last = time.monotonic()
    receiver.start()
    try:
        while args.duration is None or time.monotonic() - start < args.duration:
            if receiver.record_error is not None:
                break
            time.sleep(max(0.0, 1.0 - (time.monotonic() - last)))
            now = time.monotonic()
            line = _line(receiver, rates.take(now - last, receiver.hello), now - start)
            last = now
            print(json.dumps(line)) if args.json else _print_text(line)
    except KeyboardInterrupt:
        pass
    finally:
        receiver.close()
    summary = dict(_line(receiver, {}, time.monotonic() - start), summary=True)
    summary.update(receiver.counters())
    if args.json:
        print(json.dumps(summary))
    else:
        print("summary: " + ", ".join("%s %s" % kv for kv in receiver.counters().items()))
    if receiver.record_error is not None:
        raise CliError("%s (the log holds what was read before)" % receiver.record_error)
    return 0
