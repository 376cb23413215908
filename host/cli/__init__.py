"""The `neurohand` command. Each subcommand lives in its own module with register(subparsers).

Only the module of the command being run is imported (with what it needs: torch for
training, not for `neurohand receive`), so a command starts in the time its own imports
take; `neurohand --help`, or a name that is no command, lists the commands from COMMANDS
without importing any of them.
"""

import argparse
import importlib
import signal
import sys
import threading

from .. import __version__
from ..atomicfile import WriteError
from ..heap import keep_freed_memory
from .common import CliError

# command name -> (its module, its line in the help), in the order of the help
COMMANDS = {
    "receive": ("receive", "receive the hand's spikes from a serial port and report once a second"),
    "decode": ("decode", "decode a captured serial byte log"),
    "hil": ("hil", "run the firmware in the MicroPython unix port against the simulated hand"),
    "flash": ("flash", "compile the firmware with mpy-cross and deploy it with mpremote"),
    "bench": ("bench", "run a benchmark"),
    "simulate": (
        "simulate",
        "simulate a dataset of the hand (grasps of the 14 objects, or materials)",
    ),
    "dataset": ("dataset", "inspect or validate a dataset folder"),
    "import": ("import_cmd", "convert another lab's recordings into a dataset (iCub grasps, ...)"),
    "plot": ("plot", "figures of a dataset's trials"),
    "material": (
        "material",
        "classify materials from the palm's temperatures (thermoreceptor + differentiator)",
    ),
    "encode": ("encode", "encode a dataset into a spike tensor"),
    "train": ("train", "train a classifier on a dataset"),
    "evaluate": ("evaluate", "the paper's Tables I and II, repeated splits"),
    "test": ("score", "score a trained model on other data"),
    "export": ("export", "export a spiking model to NIR"),
    "run": ("run", "run the hand live (or the simulated hand) with a model"),
    "demo": ("demo", "the simulated hand end to end: simulate, train, classify live"),
    "record": ("record", "record labelled grasps into a dataset"),
}

# Commands that train or run the SNN on whole trials: their processes keep freed memory for
# reuse (heap.py: its whole-sequence tensors are not faulted in again at every step).
BATCH_SNN_COMMANDS = ("train", "evaluate", "test", "demo", "bench")


def summary(name):
    """The command's line in `neurohand --help`."""
    return COMMANDS[name][1]


def build_parser(commands=COMMANDS):
    parser = argparse.ArgumentParser(
        prog="neurohand",
        description="Neuromorphic touch for a sensorized soft hand: spike protocol, "
        "receptor encoders, spiking classifiers, and the simulated hand.",
    )
    parser.add_argument("--version", action="version", version="neurohand " + __version__)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    if len(commands) == 1:
        (name,) = commands
        importlib.import_module("." + COMMANDS[name][0], __name__).register(subparsers)
    else:  # the list of commands: their names and lines, without importing their modules
        for name in commands:
            subparsers.add_parser(name, help=summary(name), add_help=False)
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
    if args.command in BATCH_SNN_COMMANDS:
        keep_freed_memory()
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
