"""The `neurohand` command. Each subcommand lives in its own module with register(subparsers).

Only the module of the command being run is imported (with what it needs: torch for
training, not for `neurohand receive`), so a command starts in the time its own imports
take; `neurohand --help`, or a name that is no command, builds the whole parser.
"""

import argparse
import importlib
import signal
import sys
import threading

from .. import __version__
from ..atomicfile import WriteError
from .common import CliError

# command name -> its module, in the order of the help
COMMANDS = {
    "receive": "receive", "decode": "decode", "hil": "hil", "flash": "flash", "bench": "bench",
    "simulate": "simulate", "dataset": "dataset", "import": "import_cmd", "plot": "plot",
    "material": "material", "encode": "encode", "train": "train", "evaluate": "evaluate",
    "test": "score", "export": "export", "run": "run", "demo": "demo", "record": "record",
}  # fmt: skip


def build_parser(commands=COMMANDS):
    parser = argparse.ArgumentParser(
        prog="neurohand",
        description="Neuromorphic touch for a sensorized soft hand: spike protocol, "
        "receptor encoders, spiking classifiers, and the simulated hand.",
    )
    parser.add_argument("--version", action="version", version="neurohand " + __version__)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in commands:
        importlib.import_module("." + COMMANDS[name], __name__).register(subparsers)
    return parser


def _command(argv):
    """argv's command, when its first word is one (None: build every command's parser)."""
    return argv[0] if argv and argv[0] in COMMANDS else None


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    name = _command(argv)
    parser = build_parser((name,) if name else COMMANDS)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    previous = _sigterm_as_interrupt()
    try:
        return args.func(args) or 0
    except (CliError, WriteError) as error:  # WriteError: a failed write (a full disk)
        print("neurohand %s: error: %s" % (args.command, error), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("neurohand %s: interrupted" % args.command, file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _sigterm_as_interrupt():
    """SIGTERM (a `kill`, a service manager, a closed terminal's shell) ends a command as
    Ctrl-C does: what it was writing is closed and its summary printed. Returns the handler
    it replaced (None off the main thread, where signals cannot be set)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _interrupt)
