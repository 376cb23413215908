"""The .npz archives of trials and spike tensors, checked before NumPy reads them.

np.load trusts what an archive declares: a member whose .npy header claims a 10**13-element
array is allocated before its data is found missing, and a small file can inflate to
gigabytes. check_npz reads only the zip directory and each member's .npy header, and
refuses a member that would inflate past MAX_MEMBER_BYTES or whose header does not match
the bytes it holds.
"""

import zipfile
import zlib

import numpy as np

MAX_MEMBER_BYTES = 1 << 30  # 1 GiB inflated: an hour of every sensor of a hand is ~0.2 GiB


def check_npz(source, fail):
    """source: a path or a binary file object of an .npz archive; fail(message) raises.
    Returns nothing when every member is an .npy array of the size its header declares."""
    try:
        archive = zipfile.ZipFile(source)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as error:
        fail("not a readable archive (%s)" % str(error).split("\n")[0])
    with archive:
        for info in archive.infolist():
            if info.file_size > MAX_MEMBER_BYTES:
                fail("%s inflates to %.3g GB; an array may hold at most %g GB"
                     % (info.filename, info.file_size / 1e9, MAX_MEMBER_BYTES / 1e9))  # fmt: skip
            _check_header(archive, info, fail)


def _check_header(archive, info, fail):
    try:
        with archive.open(info) as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            header = f.tell()
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error,
            NotImplementedError, RuntimeError) as error:  # fmt: skip
        fail("%s: not an .npy array (%s)" % (info.filename, str(error).split("\n")[0]))
    if dtype.hasobject:
        fail("%s: holds Python objects, which are never loaded" % info.filename)
    size = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if size + header != info.file_size:
        fail("%s declares a %s %s array (%d bytes) but holds %d"
             % (info.filename, "x".join(map(str, shape)) or "scalar", dtype, size,
                info.file_size - header))  # fmt: skip
