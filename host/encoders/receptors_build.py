"""cffi build script of neurohand._receptors, two C units with one header (csrc/receptors.h):
csrc/receptors.c, the Izhikevich kernel every receptor neuron of the host runs and the
material task's differentiator neuron, and csrc/currents.c, a source's samples -> the
receptors' input currents (currents.py).

Run by setuptools (cffi_modules in setup.py) during `pip install`. -ffp-contract=off keeps
every multiply and add separate, as numpy computes them, so C and the numpy reference give
the same spikes bit for bit.
"""

import os
from pathlib import Path

from cffi import FFI

_CSRC = Path(__file__).resolve().parent.parent / "csrc"

HEADER = (_CSRC / "receptors.h").read_text()


def cdef_of(header):
    """The header's declarations as cffi's cdef reads them: without its include guard and
    includes (cffi takes the declarations and the integer #defines as they are)."""
    skipped = ("#ifndef", "#endif", "#include", "#define NH_RECEPTORS_H")
    return "\n".join(line for line in header.splitlines() if not line.startswith(skipped))


ffibuilder = FFI()
ffibuilder.cdef(cdef_of(HEADER))
ffibuilder.set_source(
    "neurohand._receptors",
    '#include "receptors.h"\n',
    # relative to the working folder: setuptools refuses absolute paths in an sdist
    sources=[os.path.relpath(_CSRC / name) for name in ("receptors.c", "currents.c")],
    include_dirs=[os.path.relpath(_CSRC)],
    extra_compile_args=["-O3", "-std=gnu99", "-ffp-contract=off"],
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
