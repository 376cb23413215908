"""neurohand encode --data DIR --out SPIKES.npz: encode every trial of a dataset into the
spike-tensor format (neurohand.dataset.spikes) that training reads, so the encoding is done
once; the same file format brings other event-based datasets in."""

from tqdm import tqdm

from ..dataset import DatasetError, open_dataset
from ..dataset.spikes import describe, save_spikes
from ..encoders.batch import encode_dataset
from . import summary
from .common import CliError, cannot_write, check_bin_ms, output_path, print_json


def register(subparsers):
    p = subparsers.add_parser("encode", help=summary("encode"),
                              description=__doc__)  # fmt: skip
    p.add_argument("--data", required=True, metavar="DIR", help="a dataset folder")
    p.add_argument("--out", required=True, metavar="SPIKES.npz")
    p.add_argument("--bin-ms", type=float, default=20.0, help="bin width (20 ms)")
    p.add_argument("--seed", type=int, default=0, help="of the spindle encoder's draws")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the CPUs)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args):
    check_bin_ms(args.bin_ms)
    if args.workers is not None and args.workers < 1:
        raise CliError("--workers must be >= 1")
    output_path(args.out)
    try:
        dataset = open_dataset(args.data)
        with tqdm(total=len(dataset), desc="encoding", unit="trial",
                  disable=args.no_progress) as bar:  # fmt: skip
            tensor = encode_dataset(dataset, args.bin_ms, args.workers, args.seed, bar.update)
    except DatasetError as error:
        raise CliError(str(error)) from None
    try:
        save_spikes(args.out, tensor)
    except OSError as error:
        raise cannot_write(args.out, error) from None
    print_json(describe(tensor))
    return 0
