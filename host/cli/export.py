"""neurohand export MODEL --nir OUT: a trained spiking classifier as a NIR graph (CubaLIF
nodes; see neurohand.snn.nir_export for the time-step convention and the delays)."""

from ..snn.nir_export import SNNTORCH_DT, export_nir
from ..training import modelfile
from . import summary
from .common import CliError, cannot_write, output_path


def register(subparsers):
    p = subparsers.add_parser("export", help=summary("export"), description=__doc__)
    p.add_argument("model", metavar="MODEL", help="a model file from neurohand train")
    p.add_argument("--nir", required=True, metavar="OUT", help="the NIR file to write")
    p.add_argument(
        "--dt",
        type=float,
        default=None,
        help="the simulation step the time constants assume, in seconds "
        "(default %g, what snnTorch's importer uses)" % SNNTORCH_DT,
    )
    p.add_argument(
        "--real-dt",
        action="store_true",
        help="use the model's own bin width as dt (physical time constants)",
    )
    p.add_argument(
        "--delays",
        action="store_true",
        help="put the one-step delays between layers in the graph (nir.Delay)",
    )
    p.set_defaults(func=run)


def run(args):
    try:
        model, classifier = modelfile.load(args.model)
    except modelfile.ModelFileError as error:
        raise CliError(str(error)) from None
    if model["model"] != "snn":
        raise CliError("%s is a %s model: only spiking models export to NIR"
                       % (args.model, model["model"]))  # fmt: skip
    if args.dt is not None and args.real_dt:
        raise CliError("give --dt or --real-dt, not both")
    dt = args.dt if args.dt is not None else SNNTORCH_DT
    if args.real_dt:
        dt = model["inputs"]["bin_ms"] / 1000.0
    if not dt > 0:
        raise CliError("--dt must be > 0")
    output_path(args.nir)
    try:
        export_nir(classifier.network_, args.nir, dt=dt, delays=args.delays)
    except RuntimeError as error:
        raise CliError(str(error)) from None
    except OSError as error:
        raise cannot_write(args.nir, error) from None
    print(
        "wrote %s: %d blocks, dt %g s%s"
        % (args.nir, len(classifier.network_.blocks), dt, ", with delays" if args.delays else "")
    )
    return 0
