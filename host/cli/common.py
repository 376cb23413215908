"""What every subcommand shares."""

import json
import sys

from tqdm import tqdm


class CliError(Exception):
    """A user mistake or an unusable input: reported as one line, exit status 2."""


def print_json(obj):
    json.dump(obj, sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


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
        if self.bar is not None:
            self.bar.close()
