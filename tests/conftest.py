import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from neurohand.board import micropython_port

ROOT = Path(__file__).resolve().parent.parent
VECTOR_DIR = ROOT / "shared_protocol" / "vectors"
TESTS = Path(__file__).resolve().parent

sys.path.insert(0, str(TESTS))  # the portable helpers (protocol_vectors) import as top level

# The property tests check results, not speed: on a loaded, shared machine neither input
# generation nor an example may fail for taking long (tests that set their own settings
# inherit this).
settings.register_profile("shared-machine", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
settings.load_profile("shared-machine")


@pytest.fixture(scope="session")
def run_micropython():
    """Run a script in the real MicroPython unix port; missing port is a failure, not a skip."""
    if micropython_port.find_micropython() is None:
        pytest.fail("micropython not found: " + micropython_port.INSTALL_HINT)

    def run(script, *args, extra_path=()):
        return micropython_port.run_script(script, *args, extra_path=[TESTS, *extra_path])

    return run


@pytest.fixture(scope="session")
def grasps(tmp_path_factory):
    """A small simulated dataset: 2 objects x 3 poses x 4 trials (tests must not change it)."""
    from neurohand.cli import main

    out = tmp_path_factory.mktemp("data") / "grasps"
    assert main(["simulate", "grasp", "--out", str(out), "--objects", "mug,banana",
                 "--trials-per-pose", "4", "--no-progress"]) == 0  # fmt: skip
    return out
