"""neurohand plot trial FILE --out fig.png: the signals and spikes of one trial."""

from ..dataset import DatasetError, read_trial
from . import summary
from .common import CliError, cannot_write


def register(subparsers):
    p = subparsers.add_parser("plot", help=summary("plot"), description=__doc__)
    sub = p.add_subparsers(dest="figure", metavar="FIGURE", required=True)
    t = sub.add_parser("trial", help="fingertip force, stretch, skin, and the spike raster")
    t.add_argument("file", help="a trial file of a dataset (trial-00001.npz)")
    t.add_argument("--out", required=True, help="the figure to write (.png, .pdf, .svg)")
    t.set_defaults(func=run)


def run(args):
    from ..plot import plot_trial  # matplotlib only when a figure is wanted

    try:
        trial = read_trial(args.file)
    except DatasetError as error:
        raise CliError(str(error)) from None
    if not any(len(stream.t) for stream in trial.streams.values()):
        raise CliError("%s: the trial holds no samples to plot" % args.file)
    try:
        plot_trial(trial, args.out)
    except DatasetError as error:  # what its encoding needs from the trial, missing
        raise CliError(str(error)) from None
    except OSError as error:
        raise cannot_write(args.out, error) from None
    except ValueError as error:
        raise CliError("cannot write %s: %s" % (args.out, error)) from None
    print("wrote %s" % args.out)
    return 0
