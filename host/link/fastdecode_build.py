"""cffi build script of neurohand._fastdecode, the bulk log decoder (csrc/fastdecode.c).

Run by setuptools (cffi_modules in setup.py) during `pip install`. The protocol constants are
generated from shared_protocol/constants.py, so the C code never spells a protocol number.
"""

import importlib.util
import struct
import sys
from pathlib import Path

from cffi import FFI

_HERE = Path(__file__).resolve().parent
_CONSTANTS = _HERE.parent.parent / "shared_protocol" / "constants.py"

_EXPORTED = (
    "UNCHECKED_MAX",
    "PROTOCOL_VERSION",
    "HELLO",
    "SPIKES",
    "RAW",
    "STATUS",
    "COMMAND",
    "ACK",
    "SESSION",
    "HEADER_SIZE",
    "CRC_SIZE",
    "MAX_BODY",
    "MAX_ENCODED",
    "SEQ_MODULO",
    "TIME_MODULO",
    "MAX_WINDOW_TICKS",
    "COUNT_K_BITS",
    "SUBSET_FIELD_BITS",
    "HELLO_FIXED_SIZE",
    "HELLO_PARAMETERS_SIZE",
    "HELLO_RATE_OFFSET",
    "SESSION_SIZE",
    "MAX_DEVICE_ID",
    "STATUS_FIXED_SIZE",
    "CMD_PING",
    "ACK_OK",
)

CDEF = """
typedef struct {
    int64_t frames_ok, crc_errors, cobs_errors, short_frames, oversize_frames;
    int64_t version_errors, resyncs, bytes_discarded, pending_bytes;
    int64_t sessions, sequence_gaps, frames_lost, malformed, unknown_types;
    int64_t spike_frames_without_session, spikes;
    int64_t by_type[7];
} nh_counters;
int64_t nh_decode_log(const uint8_t *data, int64_t n, int32_t *session, int32_t *neuron,
                      int64_t *tick, int64_t capacity, int64_t *hello_runs,
                      int64_t hello_capacity, nh_counters *c);
"""


def _load_constants():
    """shared_protocol/constants.py of this checkout, run as a module of its package (it takes
    const from compat.py there), under a private name: the build needs no installed copy."""
    package = _CONSTANTS.parent
    spec = importlib.util.spec_from_file_location(
        "_nh_protocol", package / "__init__.py", submodule_search_locations=[str(package)]
    )
    sys.modules["_nh_protocol"] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sys.modules["_nh_protocol"])
    return importlib.import_module("_nh_protocol.constants")


def generated_header():
    constants = _load_constants()
    lines = ["/* generated from shared_protocol/constants.py by fastdecode_build.py */"]
    lines += ["#define NH_%s %d" % (name, getattr(constants, name)) for name in _EXPORTED]
    sizes = [-1] * 256
    for command, fmt in constants.COMMAND_ARG_FORMATS.items():
        sizes[command] = struct.calcsize(fmt) if fmt else 0
    lines.append("static const int nh_command_arg_size[256] = {%s};" % ", ".join(map(str, sizes)))
    return "\n".join(lines) + "\n"


ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "neurohand._fastdecode",
    generated_header() + (_HERE.parent / "csrc" / "fastdecode.c").read_text(),
    extra_compile_args=["-O3", "-std=c99"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
