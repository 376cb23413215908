"""neurohand simulate grasp|material --out DIR: simulated datasets of the hand (hil_sim)."""

import importlib

from . import summary
from .common import CliError, cannot_write

# name -> module with HELP, add_arguments(parser) and simulate(args) -> manifest
GENERATORS = {"grasp": "hil_sim.grasp", "material": "hil_sim.material"}


def register(subparsers):
    p = subparsers.add_parser(
        "simulate",
        help=summary("simulate"),
        description=__doc__,
    )
    sub = p.add_subparsers(dest="world", metavar="WORLD", required=True)
    for name, module_name in GENERATORS.items():
        module = importlib.import_module(module_name)
        g = sub.add_parser(name, help=module.HELP, description=module.__doc__)
        g.add_argument("--out", required=True, metavar="DIR", help="the dataset folder")
        g.add_argument("--seed", type=int, default=1)
        g.add_argument("--workers", type=int, default=None, help="processes (all cores)")
        g.add_argument("--no-progress", action="store_true")
        module.add_arguments(g)
        g.set_defaults(func=_runner(module))


def _runner(module):
    def run(args):
        if args.workers is not None and args.workers < 1:
            raise CliError("--workers must be at least 1")
        try:
            manifest = module.simulate(args)
        except ValueError as error:
            raise CliError(str(error)) from None
        except OSError as error:
            raise cannot_write(args.out, error) from None
        print("wrote %d trials to %s" % (len(manifest["trials"]), args.out))
        return 0

    return run
