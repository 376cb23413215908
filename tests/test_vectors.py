"""The golden vectors, under CPython, the MicroPython unix port, and the C fast path."""

import json

import numpy as np
import protocol_vectors
import pytest
from conftest import TESTS, VECTOR_DIR

from neurohand.link.fastdecode import decode_log as fast_decode_log


def _cases(name):
    return json.loads((VECTOR_DIR / (name + ".json")).read_text())["cases"]


@pytest.mark.parametrize("name", protocol_vectors.VECTOR_FILES)
def test_vectors_cpython(name):
    for case in _cases(name):
        assert protocol_vectors.CHECKS[name](case), case.get("name")


def test_vectors_micropython(run_micropython):
    proc = run_micropython(TESTS / "protocol_vectors.py", VECTOR_DIR)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    total = sum(len(_cases(name)) for name in protocol_vectors.VECTOR_FILES)
    assert proc.stdout.strip().splitlines()[-1] == "%d passed, 0 failed" % total


@pytest.mark.parametrize("case", _cases("streams"), ids=lambda c: c["name"])
def test_stream_vectors_fast_path(case):
    counters, session, neuron, tick, _ = fast_decode_log(bytes.fromhex(case["wire"]))
    assert {k: counters[k] for k in case["counters"]} == case["counters"]
    got = np.stack([session, neuron, tick], axis=1).tolist() if len(tick) else []
    assert got == case["spikes"]


def test_vector_files_cover_every_frame_type():
    from shared_protocol import constants as C

    types = {case["type"] for case in _cases("frames")}
    assert {C.HELLO, C.SPIKES, C.RAW, C.STATUS, C.COMMAND, C.ACK} <= types
    commands = {case["fields"]["command"] for case in _cases("frames") if case["type"] == C.COMMAND}
    assert commands == set(C.COMMAND_ARG_FORMATS)
