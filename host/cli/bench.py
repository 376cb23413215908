"""neurohand bench ...: benchmarks that report ratios measured side by side in one run."""

from ..bench import encoders, evaluation, firmware, live, protocol, snn
from . import summary
from .common import CliError, print_json

BENCHMARKS = (protocol, firmware, encoders, snn, live, evaluation)


def register(subparsers):
    p = subparsers.add_parser("bench", help=summary("bench"), description=__doc__)
    sub = p.add_subparsers(dest="benchmark", metavar="BENCHMARK", required=True)
    for module in BENCHMARKS:
        b = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__)
        b.add_argument("--json", action="store_true", help="print one JSON object")
        module.add_arguments(b)
        b.set_defaults(func=_runner(module))


def _runner(module):
    def run(args):
        try:
            result = module.run(args)
        except ValueError as error:  # an option out of range
            raise CliError(str(error)) from None
        if args.json:
            print_json(result)
        else:
            for key, value in result.items():
                print("%-40s %s" % (key, value))
        return 0

    return run
