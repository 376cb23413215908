"""The C library's allocator told to keep freed memory for reuse, for training.

A training step of the SNN allocates whole-sequence tensors (batch x neurons x steps floats:
65 MB for batch 32, 512 neurons and 1000 steps) and frees them at its end. glibc's malloc
serves blocks above its mmap threshold (32 MB at most) with fresh mappings and unmaps them when
they are freed, so every step faults its tensors' pages in again. With mappings off (M_MMAP_MAX
0) and a trim threshold of 1 GiB, freed blocks stay in the heap and the next step reuses them:
`neurohand bench snn` ran the fused training step 1.55-1.87x as fast at its default shape and
1.05-1.40x at the recipe's (batch 8, 172 steps), with a peak resident size 6 % higher; a
`neurohand train` of the recipe's shape took as long either way (README, bench snn). The
arithmetic is untouched. A preloaded jemalloc or tcmalloc, which PyTorch's CPU tuning guide
suggests, does the same; this needs nothing installed. Anywhere but glibc nothing changes.

The setting is the process's: the commands that train call keep_freed_memory() (the CLI and
the evaluation's worker processes); a script that trains can call it too. The environment
variable NEUROHAND_KEEP_FREED_MEMORY=0 leaves the allocator as it is.
"""

import ctypes
import os
import sys

M_TRIM_THRESHOLD = -1  # mallopt's parameters (malloc.h)
M_MMAP_MAX = -4
TRIM_THRESHOLD = 1 << 30  # bytes of free heap top kept before any is given back

_changed = None


def keep_freed_memory():
    """Tell glibc's malloc to keep freed memory (module docstring), once per process.
    Returns whether the allocator was changed: False off glibc."""
    global _changed
    if _changed is None:
        _changed = _set_glibc_options()
    return _changed


def _set_glibc_options():
    if os.environ.get("NEUROHAND_KEEP_FREED_MEMORY") == "0" or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        return False
    # only glibc has gnu_get_libc_version: another libc's mallopt takes other meanings
    if not (hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallopt")):
        return False
    mallopt = libc.mallopt
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
