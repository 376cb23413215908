"""Evaluations that survive interruption and train anywhere: the resumable output folder
(runstore.py), worker processes and Ray tasks (engines.py), each giving the results a serial
evaluation gives, and the GPU paths (skipped without a GPU)."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from neurohand.cli import main
from neurohand.training import engines
from neurohand.training.data import Inputs
from neurohand.training.estimator import Classifier
from neurohand.training.runs import Job, comparable
from neurohand.training.runstore import RunStore, StoreError, code_hash

# A small evaluation: 3 models x 2 tasks x 2 repeats, a few seconds a run.
SMOKE = ["--models", "snn,lstm,transformer", "--tasks", "object,object-pose", "--repeats", "2",
         "--epochs", "3", "--no-progress"]  # fmt: skip
CLI = "import sys; from neurohand.cli import main; sys.exit(main())"


@pytest.fixture(scope="module")
def serial(grasps, tmp_path_factory):
    """The uninterrupted serial evaluation, one thread per run."""
    out = tmp_path_factory.mktemp("serial")
    assert main(["evaluate", "--data", str(grasps), "--out", str(out), "--threads", "1"]
                + SMOKE) == 0  # fmt: skip
    return json.loads((out / "results.json").read_text())


def _same_runs(a, b):
    assert [comparable(r) for r in a["runs"]] == [comparable(r) for r in b["runs"]]
    assert a["table1"].keys() == b["table1"].keys()


@pytest.mark.slow
def test_killed_evaluation_resumes_to_the_uninterrupted_results(grasps, serial, tmp_path):
    """SIGKILL mid-way, then the same command with two workers: the finished runs are
    reused, the rest trained, and every result equals the serial run's."""
    out = tmp_path / "eval"
    argv = ["evaluate", "--data", str(grasps), "--out", str(out), "--threads", "1"] + SMOKE
    proc = subprocess.Popen([sys.executable, "-c", CLI] + argv, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    while len(list((out / "runs").glob("*.json"))) < 3 and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = len(list((out / "runs").glob("*.json")))
    assert 3 <= kept < 12 and not (out / "results.json").exists()
    assert main(argv + ["--workers", "2"]) == 0
    resumed = json.loads((out / "results.json").read_text())
    assert resumed["reused_runs"] == kept and resumed["settings"]["workers"] == 2
    _same_runs(resumed, serial)
    assert not (out / "inputs").exists()  # the workers' input files are gone


@pytest.mark.slow
def test_a_killed_parent_takes_its_workers_with_it(grasps, tmp_path):
    out = tmp_path / "eval"
    argv = ["evaluate", "--data", str(grasps), "--out", str(out), "--workers", "2"] + SMOKE
    proc = subprocess.Popen([sys.executable, "-c", CLI] + argv, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    while not list((out / "runs").glob("*.json")) and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    children = _children(proc.pid)
    assert children  # the two workers (and multiprocessing's resource tracker)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _assert_gone(children)


@pytest.mark.slow
def test_sigterm_stops_the_workers_and_says_what_is_kept(grasps, tmp_path):
    """SIGTERM (or Ctrl-C) mid-way: exit status 130 within seconds, the workers gone, the
    queue of jobs nobody will read not blocking the exit, and the folder named."""
    out = tmp_path / "eval"
    argv = ["evaluate", "--data", str(grasps), "--out", str(out), "--workers", "2"]
    argv += SMOKE[:4] + ["--repeats", "4", "--epochs", "3", "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-c", CLI] + argv, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while not list((out / "runs").glob("*.json")) and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    children = _children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert "finished runs are kept in %s" % out in err and "Traceback" not in err
    _assert_gone(children)


def _assert_gone(pids, within_s=10):
    """The processes end within a few seconds (multiprocessing's resource tracker sees its
    parent's end only when it next reads)."""
    deadline = time.monotonic() + within_s
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in pids if _alive(pid)]


def _children(pid):
    with open("/proc/%d/task/%d/children" % (pid, pid)) as f:
        return [int(x) for x in f.read().split()]


def _alive(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.slow
def test_ray_tasks_give_the_serial_results(grasps, serial, tmp_path):
    """The command line's --ray path, on a Ray instance this test starts; its results stream
    into the resumable folder."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        out = tmp_path / "eval"
        argv = ["evaluate", "--data", str(grasps), "--out", str(out), "--ray", "auto"]
        assert main(argv + SMOKE) == 0
    finally:
        ray.shutdown()
    results = json.loads((out / "results.json").read_text())
    assert results["settings"]["engine"] == "ray" and len(list(out.glob("runs/*.json"))) == 12
    _same_runs(results, serial)


@pytest.mark.parametrize("address, message", [
    ("127.0.0.1:1", "cannot reach the Ray cluster at 127.0.0.1:1"),
    ("nowhere", "--ray takes auto, local or HOST:PORT"),
])  # fmt: skip
def test_ray_missing_or_unreachable_is_one_clear_line(grasps, address, message, capsys):
    """At once (Ray itself would retry for minutes), before the data are encoded."""
    argv = ["evaluate", "--data", str(grasps), "--ray", address, "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err or "pip install 'neurohand[cluster]'" in err
    assert "Traceback" not in err


def test_a_changed_configuration_is_refused_not_mixed_in(tmp_path):
    RunStore(tmp_path, {"epochs": 12, "data_sha256": "ab"}).open().save("snn_x", {"a": 1})
    with pytest.raises(StoreError, match="epochs: 12 there, 3 now"):
        RunStore(tmp_path, {"epochs": 3, "data_sha256": "ab"}).open()
    with pytest.raises(StoreError, match="data_sha256"):
        RunStore(tmp_path, {"epochs": 12, "data_sha256": "cd"}).open()
    store = RunStore(tmp_path, {"epochs": 12, "data_sha256": "ab"}).open()
    assert store.done(["snn_x", "snn_y"]) == {"snn_x": {"a": 1}}
    (tmp_path / "runs" / "snn_y.json").write_text('{"trunc')
    with pytest.raises(StoreError, match="snn_y.json is not a run's result"):
        store.done(["snn_x", "snn_y"])
    (tmp_path / "evaluation.json").write_text("[")
    with pytest.raises(StoreError, match="not an evaluation's header"):
        store.open()


def test_the_code_hash_follows_the_source_and_nothing_else(tmp_path):
    (tmp_path / "pkg" / "snn").mkdir(parents=True)
    (tmp_path / "fw").mkdir()
    (tmp_path / "pkg" / "snn" / "cuba.py").write_text("THRESHOLD = 1.25\n")
    (tmp_path / "pkg" / "kernel.c").write_text("int x;\n")
    (tmp_path / "fw" / "config.py").write_text("SPINDLE = {}\n")
    roots = {"neurohand": tmp_path / "pkg", "firmware": tmp_path / "fw"}
    first = code_hash(roots)
    (tmp_path / "pkg" / "README.md").write_text("notes")
    (tmp_path / "pkg" / "snn" / "__pycache__").mkdir()
    (tmp_path / "pkg" / "snn" / "__pycache__" / "cuba.py").write_text("stale copy")
    assert code_hash(roots) == first  # documentation and caches are not code
    (tmp_path / "fw" / "config.py").write_text("SPINDLE = {'ia_base_hz': 0}\n")
    second = code_hash(roots)
    assert second != first
    (tmp_path / "pkg" / "kernel.c").write_text("int y;\n")
    assert code_hash(roots) not in (first, second)
    assert len(code_hash()) == 64  # the installed package's


@pytest.mark.slow  # trains a run on the command line
def test_runs_of_other_code_are_refused_on_the_command_line(grasps, tmp_path, capsys,
                                                            monkeypatch):  # fmt: skip
    """A checkout changed between two evaluations into one folder (same version number):
    the stored runs are not reused as if the new code had trained them."""
    argv = ["evaluate", "--data", str(grasps), "--out", str(tmp_path / "eval"), "--models",
            "snn", "--tasks", "object", "--repeats", "1", "--epochs", "1",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    monkeypatch.setattr("neurohand.cli.evaluate.code_hash", lambda: "0" * 64)
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "another configuration (code_sha256:" in err and "Traceback" not in err


@pytest.mark.slow  # trains runs on the command line
def test_a_changed_dataset_is_refused_on_the_command_line(grasps, tmp_path, capsys):
    data = tmp_path / "data"
    data.mkdir()
    for f in grasps.iterdir():
        (data / f.name).write_bytes(f.read_bytes())
    argv = ["evaluate", "--data", str(data), "--out", str(tmp_path / "eval"), "--models",
            "snn", "--tasks", "object", "--repeats", "1", "--epochs", "1",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    manifest = json.loads((data / "manifest.json").read_text())
    manifest["name"] = "renamed"  # any change to the data's bytes counts
    (data / "manifest.json").write_text(json.dumps(manifest))
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "another configuration (data_sha256:" in err and "Traceback" not in err


@pytest.mark.slow  # trains runs on the command line
def test_one_progress_bar_counts_reused_runs_and_those_training(grasps, tmp_path, capsys):
    argv = ["evaluate", "--data", str(grasps), "--out", str(tmp_path / "eval"), "--models",
            "snn", "--tasks", "object", "--epochs", "1"]  # fmt: skip
    assert main(argv + ["--repeats", "2", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(argv + ["--repeats", "3"]) == 0  # the third repeat is new
    err = capsys.readouterr().err
    assert "runs:  67%" in err and "2/3" in err and "1 training" in err
    assert "3/3" in err and "snn object all repeat 2" in err and "repeat 0" not in err


@pytest.mark.slow
def test_a_failed_run_in_a_worker_is_reported_with_its_name():
    X = np.full((20, 3, 8), np.nan, dtype=np.float32)
    y = np.arange(20) % 2
    inputs = Inputs(X, y, ["a", "b"], ["c0", "c1", "c2"], {"input": "spikes"})
    job = Job("lstm", "object", "all", 0, 0, np.arange(14), np.arange(14, 20),
              {"epochs": 1, "device": "cpu"})  # fmt: skip
    runs = engines.Processes(2, threads=1).run([job], lambda key: inputs)
    with pytest.raises(engines.RunError, match="lstm_object_all_r0: ValueError: training "
                                               "diverged"):  # fmt: skip
        list(runs)


ABANDONED = """
import numpy as np
from neurohand.training import engines
from neurohand.training.data import Inputs
from neurohand.training.runs import Job

if __name__ == "__main__":  # spawn imports this file again in each worker
    X = np.random.default_rng(0).poisson(1, (20, 3, 8)).astype(np.float32)
    inputs = Inputs(X, np.arange(20) % 2, ["a", "b"], ["c0", "c1", "c2"], {})
    bulky = {"epochs": 1, "device": "cpu", "padding": "x" * (1 << 20)}
    jobs = [Job("snn", "object", "all", r, 0, np.arange(14), np.arange(14, 20), bulky)
            for r in range(40)]
    runs = engines.Processes(2, threads=1).run(jobs, lambda key: inputs)
    next(runs)
    runs.close()  # as an interrupted evaluation does: 39 jobs, 39 MB, never read
    print("closed")
"""


@pytest.mark.slow
def test_jobs_left_unread_do_not_hold_up_the_exit(tmp_path):
    """The job queue's feeder thread would wait forever at exit to push jobs no worker
    will read (more than a pipe holds): an interrupted evaluation must still end."""
    script = tmp_path / "abandon.py"
    script.write_text(ABANDONED)
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 0 and "closed" in proc.stdout, proc.stderr[-2000:]


def test_threads_are_shared_out_among_the_workers():
    cpus = engines.available_cpus()
    assert engines.Processes(2).threads == max(1, cpus // 2)
    assert engines.Processes(cpus * 4).threads == 1
    assert engines.Processes(2, threads=3).threads == 3


@pytest.mark.parametrize("argv, message", [
    (["--workers", "0"], "--workers and --threads must be >= 1"),
    (["--threads", "0"], "--workers and --threads must be >= 1"),
])  # fmt: skip
def test_engine_mistakes_are_one_clear_line(argv, message, capsys):
    assert main(["evaluate", "--data", "/nonexistent"] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_auto_device_trains_where_torch_sees_a_gpu():
    X = np.random.default_rng(0).poisson(1.0, (24, 4, 10)).astype(np.float32)
    y = np.arange(24) % 2
    clf = Classifier("snn", epochs=1, settings={"hidden": [8]}, device="auto").fit(X, y)
    assert clf.device_ == ("cuda" if torch.cuda.is_available() else "cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
@pytest.mark.parametrize("model", ["snn", "lstm", "transformer"])
def test_training_on_the_gpu_predicts_like_the_cpu(model):
    rng = np.random.default_rng(0)
    X = rng.poisson(1.0, (48, 6, 12)).astype(np.float32)
    y = np.arange(48) % 3
    X[y == 1, :2] += 3  # learnable
    X[y == 2, 2:4] += 3
    if model != "snn":
        X = np.ascontiguousarray(X.transpose(0, 2, 1))
    settings = {"hidden": [16]} if model == "snn" else None
    gpu = Classifier(model, epochs=6, settings=settings, device="cuda").fit(X, y)
    cpu = Classifier(model, epochs=6, settings=settings, device="cpu").fit(X, y)
    assert gpu.device_.startswith("cuda") and next(gpu.network_.parameters()).is_cuda
    assert abs(gpu.score(X, y) - cpu.score(X, y)) <= 0.1
    assert gpu.predict_proba(X).shape == (48, 3)
