"""neurohand import FORMAT SRC --out DIR: other labs' recordings into the dataset format.

Every source file is read before anything is written. Files that cannot be read are skipped
and listed (file and line); the import fails only when none can be read. DIR must not exist
or be empty: an import never overwrites a dataset.
"""

import argparse
import importlib

from ..dataset import DatasetError
from ..importers import FORMATS
from . import summary
from .common import CliError, cannot_write


def register(subparsers):
    p = subparsers.add_parser(
        "import",
        help=summary("import"),
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="format", metavar="FORMAT", required=True)
    for name, module_name in FORMATS.items():
        module = importlib.import_module(module_name)
        g = sub.add_parser(
            name,
            help=module.HELP,
            description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        g.add_argument("src", metavar="SRC", help=module.SRC_HELP)
        g.add_argument("--out", required=True, metavar="DIR", help="the new dataset folder")
        g.add_argument("--no-progress", action="store_true")
        module.add_arguments(g)
        g.set_defaults(func=_runner(module))


def _runner(module):
    def run(args):
        try:
            summary = module.import_args(args)
        except DatasetError as error:
            raise CliError(str(error)) from None
        except OSError as error:
            raise cannot_write(args.out, error) from None
        _print_summary(summary)
        return 0

    return run


def _print_summary(s):
    print(
        "wrote %d trials of %d objects to %s (%s)"
        % (
            s["trials"],
            len(s["objects"]),
            s["out"],
            ", ".join("%s %d" % item for item in s["objects"].items()),
        )
    )
    for note in s.get("notes", []):
        print(note)
    if s["skipped"]:
        print("skipped %d files that could not be read:" % len(s["skipped"]))
        for skipped in s["skipped"]:
            print("  " + skipped["error"])
