"""What every subcommand shares."""

import json
import sys
from pathlib import Path

from tqdm import tqdm

from ..atomicfile import WriteError


class CliError(Exception):
    """A user mistake or an unusable input: reported as one line, exit status 2."""


def cannot_write(where, error):
    """The CliError of a failed write (an OSError): a WriteError names its own file (a trial
    inside a dataset folder, say); any other is named after `where`, the output given."""
    if isinstance(error, WriteError):
        return CliError(str(error))
    return CliError("cannot write %s: %s" % (error.filename or where, error.strerror or error))


# Spike bins: no finer than the encoders' 1 ms step, no wider than a second.
BIN_MS_RANGE = (1.0, 1000.0)


def check_bin_ms(bin_ms):
    """CliError for a bin width outside BIN_MS_RANGE (NaN and infinities included)."""
    low, high = BIN_MS_RANGE
    if not low <= bin_ms <= high:
        raise CliError("--bin-ms must be %g to %g ms, not %s" % (low, high, bin_ms))


def check_positive(name, value):
    """CliError unless value is a positive finite number."""
    if not 0 < value < float("inf"):
        raise CliError("%s must be a positive finite number, not %s" % (name, value))


def print_json(obj):
    json.dump(obj, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


def output_path(path, create_folder=False):
    """Check, before any work, that `path` can be written: its folder exists (or, with
    create_folder, is made) and it is not a folder itself. CliError otherwise."""
    folder = Path(path).resolve().parent
    if create_folder:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise CliError("cannot create %s: %s" % (folder, error.strerror)) from None
    if not folder.is_dir():
        raise CliError("cannot write %s: no folder %s" % (path, folder))
    if Path(path).is_dir():
        raise CliError("cannot write %s: it is a folder" % path)
    return path


class LazyBar:
    """A progress bar that appears only once there is progress to show."""

    def __init__(self, enabled, **kw):
        self.enabled, self.kw, self.bar = enabled, kw, None

    def update(self, n=1):
        if self.enabled and self.bar is None:
            self.bar = tqdm(**self.kw)
        if self.bar is not None:
            self.bar.update(n)

    def close(self):
        """Close it for good (a later update shows nothing)."""
        if self.bar is not None:
            self.bar.close()
        self.bar, self.enabled = None, False
