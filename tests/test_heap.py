"""heap.keep_freed_memory: glibc's malloc keeps a freed 64 MB block resident for reuse, where
by default it unmaps it (each run in a fresh interpreter: the setting is the process's)."""

import os
import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="mallopt's options are glibc's",
)

SCRIPT = """
import sys
import numpy as np
from neurohand.heap import keep_freed_memory

def resident_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20

changed = keep_freed_memory() if sys.argv[1] == "keep" else False
start = resident_mb()
block = np.ones(16 << 20, np.float32)  # 64 MB, above glibc's largest mmap threshold
del block
print(changed, resident_mb() - start)
"""


def _freed_block_still_resident_mb(mode, **env):
    out = subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True,
                         check=True, env=dict(os.environ, **env)).stdout.split()  # fmt: skip
    return out[0] == "True", float(out[1])


def test_freed_memory_is_kept_for_reuse_only_when_asked():
    changed, kept_mb = _freed_block_still_resident_mb("keep")
    assert changed and kept_mb > 60
    changed, default_mb = _freed_block_still_resident_mb("default")
    assert not changed and default_mb < 10


def test_the_environment_can_leave_the_allocator_alone():
    changed, kept_mb = _freed_block_still_resident_mb("keep", NEUROHAND_KEEP_FREED_MEMORY="0")
    assert not changed and kept_mb < 10
