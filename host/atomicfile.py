"""Writing files so that a failure loses nothing and names the file.

`atomic_file(path)` gives a file object whose bytes replace `path` only once they are all
written and synced: they go to a temporary file beside it, which is renamed over `path`,
and the folder is synced so that the rename survives a power cut. A crash, an interrupt or
a full disk leaves the old file (or none) and no temporary file behind.

Libraries that write into an open file (numpy, torch, json) report a full disk without a
file name, so every write here that fails raises WriteError, which names the file the
caller asked for; `writing(path)` does the same for code that opens the file itself (a
figure's savefig). The command line prints it as one line.
"""

import os
import shutil
from contextlib import contextmanager


class WriteError(OSError):
    """A file could not be written: OSError(errno, reason, path), its str() "cannot write
    PATH: reason". It pickles like any OSError, so it crosses from a worker process."""

    @classmethod
    def of(cls, path, error):
        """The WriteError of `error` (an OSError, or a library's own) writing path."""
        reason = (error.strerror or str(error)) if isinstance(error, OSError) else str(error)
        return cls(getattr(error, "errno", None), reason, os.fspath(path))

    def __str__(self):
        return "cannot write %s: %s" % (self.filename, self.strerror)


@contextmanager
def writing(path):
    """Turn an OSError raised inside the block into a WriteError naming path."""
    try:
        yield
    except WriteError:
        raise
    except OSError as error:
        raise WriteError.of(path, error) from None


@contextmanager
def atomic_file(path, mode="wb"):
    """A file object for the new content of path (mode "wb" or "w"); see the module."""
    path = os.fspath(path)
    folder = os.path.dirname(path) or "."
    tmp = os.path.join(folder, ".%s.tmp%d" % (os.path.basename(path), os.getpid()))
    try:
        with writing(path):
            with open(tmp, mode) as f:
                yield f
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _sync_folder(folder)


def copy_file(source, target):
    """Copy source to target atomically (a failed copy leaves no partial target)."""
    with open(source, "rb") as f, atomic_file(target) as out:
        shutil.copyfileobj(f, out)


def _sync_folder(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # a platform without folder descriptors: the rename is all there is
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
