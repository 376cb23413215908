"""neurohand decode LOG: decode a captured serial byte log and summarise it."""

from pathlib import Path

from ..link.spikelog import read_log
from . import summary
from .common import CliError, cannot_write, print_json


def register(subparsers):
    p = subparsers.add_parser(
        "decode",
        help=summary("decode"),
        description="Decode a raw byte log of the device's serial stream. Damage in the log "
        "(bit errors, lost bytes, garbage) is counted, not an error.",
    )
    p.add_argument("log", help="the byte log (for example written by `neurohand receive --record`)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="SPIKES.npz", help="also export the spikes as .npz")
    p.add_argument(
        "--decoder",
        choices=("fast", "portable"),
        default="fast",
        help="C bulk decoder (default) or the portable shared_protocol one; results are identical",
    )
    p.set_defaults(func=run)


def run(args):
    try:
        data = Path(args.log).read_bytes()
    except OSError as error:
        raise CliError("cannot read %s: %s" % (args.log, error.strerror or error)) from None
    log = read_log(data, args.decoder)
    if args.out:
        try:
            log.save_npz(args.out)
        except OSError as error:
            raise cannot_write(args.out, error) from None
    summary = log.summary()
    if args.json:
        print_json(summary)
    else:
        _print_text(args.log, summary)
    return 0


def _print_text(name, s):
    print(
        "%s: %d bytes discarded, %d frames ok, %d CRC errors, %d resyncs, "
        "%d sequence gaps (%d frames lost), %d malformed payloads"
        % (
            name,
            s["bytes_discarded"],
            s["frames_ok"],
            s["crc_errors"],
            s["resyncs"],
            s["sequence_gaps"],
            s["frames_lost"],
            s["malformed"],
        )
    )
    print("%d spikes in %d session(s)" % (s["spikes"], s["sessions"]))
    if s["spike_frames_without_session"]:
        print(
            "%d SPIKES frames came before any HELLO and could not be read"
            % s["spike_frames_without_session"]
        )
    for index, info in enumerate(s["sessions_info"]):
        print(
            "session %d: device %s, firmware %s, tick %d us, window %d ticks, %d neurons"
            % (
                index,
                info["device_id"] or "-",
                info["firmware"],
                info["tick_us"],
                info["window_ticks"],
                info["n_neurons"],
            )
        )
        print("  %-6s %-12s %-8s %s" % ("neuron", "sensor", "afferent", "spikes"))
        for row in s["spikes_per_neuron"]:
            if row["session"] == index:
                print(
                    "  %-6d %-12s %-8s %d"
                    % (row["neuron"], row["sensor"], row["afferent"], row["spikes"])
                )
