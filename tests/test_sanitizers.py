"""The C bulk decoder under AddressSanitizer and UndefinedBehaviorSanitizer.

host/csrc/fastdecode.c is compiled with its generated constants into a program
(tests/sanitize/decode_main.c) with `-fsanitize=address,undefined -fno-sanitize-recover`, so
that any out-of-bounds access, use of freed memory or undefined behaviour stops it with a
report. It decodes the fuzz corpus (random bytes, the golden streams, and a log with resets
announced by SESSION frames, bit-flipped, cut, with bytes inserted and deleted), starting
from small output buffers so that its out-of-capacity paths run too; its counters and
spikes must equal the portable decoder's. Skipped where gcc cannot build with the
sanitizers (set NEUROHAND_SANITIZE=require to make that a failure).
"""

import json
import os
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ROOT, TESTS, VECTOR_DIR
from test_fuzz import CLEAN

from neurohand.link.fastdecode import _COUNTER_NAMES, _TYPE_NAMES
from neurohand.link.fastdecode_build import generated_header
from shared_protocol.session import decode_log

SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]


@pytest.fixture(scope="module")
def sanitized_decoder(tmp_path_factory):
    source = tmp_path_factory.mktemp("sanitize") / "decode.c"
    source.write_text(
        generated_header()
        + (ROOT / "host" / "csrc" / "fastdecode.c").read_text()
        + (TESTS / "sanitize" / "decode_main.c").read_text()
    )
    program = source.with_suffix("")
    gcc = shutil.which("gcc")
    build = None
    if gcc is not None:
        build = subprocess.run([gcc, "-std=c99", "-O1", "-g", *SANITIZE, str(source), "-o",
                                str(program)], capture_output=True, text=True)  # fmt: skip
    if build is None or build.returncode != 0:
        why = "gcc not found" if build is None else build.stderr.strip()[-300:]
        if os.environ.get("NEUROHAND_SANITIZE") == "require":
            pytest.fail("cannot build with the sanitizers: " + why)
        pytest.skip("cannot build with the sanitizers: " + why)
    return program


def _corpus(rng):
    logs = [b"", CLEAN]
    for case in json.loads((VECTOR_DIR / "streams.json").read_text())["cases"]:
        logs.append(bytes.fromhex(case["wire"]))
    for _ in range(60):
        logs.append(rng.integers(0, 256, rng.integers(1, 3000), dtype=np.uint8).tobytes())
    for _ in range(100):
        data = bytearray(CLEAN)
        for bit in rng.integers(0, len(data) * 8, rng.integers(1, 60)):
            data[bit // 8] ^= 1 << (bit % 8)
        logs.append(bytes(data))
    for _ in range(40):
        data = bytearray(CLEAN[: rng.integers(0, len(CLEAN))])
        for at in rng.integers(0, len(data) + 1, rng.integers(0, 8)):
            data[at:at] = rng.integers(0, 256, rng.integers(1, 9), dtype=np.uint8).tobytes()
        for at in rng.integers(0, max(1, len(data)), rng.integers(0, 8)):
            del data[at : at + rng.integers(1, 9)]
        logs.append(bytes(data))
    return logs


def _portable(data):
    counters, session, neuron, tick, _ = decode_log(data)
    checksum = 0
    for s, n, t in zip(session, neuron, tick):
        checksum = (checksum * 1000003 + s * 7919 + n * 31 + t) % (1 << 64)
    names = list(_COUNTER_NAMES) + [name + "_frames" for name in _TYPE_NAMES]
    return [counters[name] for name in names] + [len(tick), checksum]


def test_the_bulk_decoder_is_clean_under_the_sanitizers(sanitized_decoder, tmp_path):
    logs = _corpus(np.random.default_rng(2026))
    paths = []
    for i, data in enumerate(logs):
        path = tmp_path / ("log%03d.bin" % i)
        path.write_bytes(data)
        paths.append(str(path))
    proc = subprocess.run([str(sanitized_decoder), *paths], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "runtime error" not in proc.stderr, proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert len(lines) == len(logs)
    for data, line in zip(logs, lines):
        assert [int(x) for x in line.split()] == _portable(data)
