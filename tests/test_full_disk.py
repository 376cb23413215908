"""A disk that fills up mid-write: the command names the file it could not write, in one
line, exits 2, and leaves no temporary file; what was there before is kept.

The writes fail for real, two ways: a file size limit (RLIMIT_FSIZE; a write past it fails
with EFBIG as one past the free space fails with ENOSPC, and Python ignores the SIGXFSZ
that comes with it), and /dev/full (every write fails with ENOSPC).
"""

import resource
import subprocess
import sys

import pytest
from test_receiver import ScriptedBoard, _wait

from neurohand.dataset import open_dataset
from shared_protocol.constants import CMD_HELLO

CLI = [sys.executable, "-c", "import sys; from neurohand.cli import main; sys.exit(main())"]


def _run_with_file_limit(limit_bytes, *argv):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run([*CLI, *argv], preexec_fn=limit, capture_output=True, text=True,
                          timeout=600)  # fmt: skip


def _one_line_naming(proc, path):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write %s: File too large" % path in lines[0], lines


def _no_temporary_files(folder):
    assert not [p.name for p in folder.rglob("*") if ".tmp" in p.name]


def test_a_full_disk_while_simulating_names_the_trial(tmp_path):
    out = tmp_path / "grasps"
    proc = _run_with_file_limit(30_000, "simulate", "grasp", "--out", str(out),
                                "--objects", "mug", "--trials-per-pose", "1",
                                "--no-progress")  # fmt: skip
    _one_line_naming(proc, out / "trial-00001.npz")
    _no_temporary_files(tmp_path)


@pytest.mark.slow  # three commands that load torch
def test_a_full_disk_names_the_spike_tensor_the_model_and_the_run(grasps, tmp_path):
    data = ["--data", str(grasps)]
    spikes = tmp_path / "spikes.npz"
    proc = _run_with_file_limit(2_000, "encode", *data, "--out", str(spikes), "--no-progress")
    _one_line_naming(proc, spikes)
    model = tmp_path / "model.pt"
    model.write_bytes(b"the previous model")
    train = ["--model", "lstm", "--epochs", "1", "--out", str(model), "--no-progress"]
    _one_line_naming(_run_with_file_limit(2_000, "train", *data, *train), model)
    assert model.read_bytes() == b"the previous model"
    runs = tmp_path / "eval"
    evaluate = [
        "--models",
        "lstm",
        "--tasks",
        "object",
        "--epochs",
        "1",
        "--no-progress",
        "--out",
        str(runs),
    ]
    _one_line_naming(_run_with_file_limit(150, "evaluate", *data, *evaluate),
                     runs / "evaluation.json")  # fmt: skip
    _no_temporary_files(tmp_path)


@pytest.mark.slow  # two command start-ups
def test_a_full_disk_keeps_the_dataset_it_adds_to(grasps, tmp_path):
    """A split whose copies cannot be written: the error names the copy (not the source),
    and no half-copied trial is left."""
    out = tmp_path / "split"
    proc = _run_with_file_limit(400, "dataset", "split", str(grasps), "--out", str(out),
                                str(tmp_path / "held"))  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "cannot write %s/trial-" % out in proc.stderr and "File too large" in proc.stderr
    assert list(out.iterdir()) == []  # no half-copied trial
    _no_temporary_files(tmp_path)
    assert len(open_dataset(grasps)) == 24  # the source is untouched


@pytest.mark.slow  # a real-time capture
def test_a_capture_to_a_full_disk_says_so_and_stops(tmp_path):
    """`receive --record /dev/full`: the first write fails with ENOSPC; the capture stops
    with one line naming the log, after its summary of what it received."""
    link = str(tmp_path / "ttyNH0")
    board = ScriptedBoard(link, session=0x7777)
    proc = subprocess.Popen([*CLI, "receive", "--port", link, "--record", "/dev/full",
                             "--duration", "20"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert _wait(lambda: CMD_HELLO in board.read_commands(), timeout=20)
        board.sender.send_hello(board.hello)
        board.send_windows(0, 5)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        board.unplug()
    assert proc.returncode == 2 and "Traceback" not in err, err
    assert err.strip().splitlines() == [
        "neurohand receive: error: cannot write /dev/full: No space left on device "
        "(the log holds what was read before)"
    ]
    assert "summary: " in out
