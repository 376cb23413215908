"""The `neurohand` command. Each subcommand lives in its own module with register(subparsers)."""

import argparse
import sys

from .. import __version__
from . import (
    bench,
    dataset,
    decode,
    demo,
    encode,
    evaluate,
    export,
    flash,
    hil,
    import_cmd,
    material,
    plot,
    receive,
    record,
    run,
    score,
    simulate,
    train,
)  # fmt: skip
from .common import CliError

SUBCOMMANDS = (
    receive, decode, hil, flash, bench, simulate, dataset, import_cmd, plot, material, encode,
    train, evaluate, score, export, run, demo, record,
)  # fmt: skip


def build_parser():
    parser = argparse.ArgumentParser(
        prog="neurohand",
        description="Neuromorphic touch for a sensorized soft hand: spike protocol, "
        "receptor encoders, spiking classifiers, and the simulated hand.",
    )
    parser.add_argument("--version", action="version", version="neurohand " + __version__)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in SUBCOMMANDS:
        module.register(subparsers)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return args.func(args) or 0
    except CliError as error:
        print("neurohand %s: error: %s" % (args.command, error), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("neurohand %s: interrupted" % args.command, file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
