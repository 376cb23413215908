"""Where an evaluation's runs train.

    Serial()            in this process, one after another (the default)
    Processes(n, t)     n worker processes on this machine, t torch threads each (by default
                        the CPUs this process may use, shared out: no oversubscription)
    Ray(address, t)     Ray tasks on a cluster (pip install neurohand[cluster]), each asking
                        for t CPUs and, when the runs train on a GPU, one GPU

Every engine has run(jobs, inputs_of, events, scratch) and yields (job, result) as runs finish, in
whatever order they finish. inputs_of(key) gives the data.Inputs of a job's inputs_key; each
distinct input is prepared once and shipped once: to worker processes as a memory-mapped
.npy file they share, to Ray through its object store (one copy per node). events(kind, job)
hears "start" when a run begins training where that can be known (serial and processes) and
"submit" where it cannot (Ray: a task waits for free CPUs on the cluster). scratch: a folder
for the worker processes' input files (None: a temporary one).

Worker processes are spawned (a fresh interpreter each), so a script that uses Processes
itself needs the usual `if __name__ == "__main__":` guard around it.
"""

import ctypes
import json
import multiprocessing
import os
import queue
import shutil
import signal
import socket
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..heap import keep_freed_memory
from .data import Inputs
from .runs import run_job


def available_cpus():
    """The CPUs this process may run on (its affinity, which a container or taskset limits)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class RunError(Exception):
    """A run failed where it trained; the message says which and why."""


class Serial:
    def __init__(self, threads=None):
        self.threads = threads

    def describe(self):
        return {"engine": "serial", "threads_per_run": self.threads}

    def run(self, jobs, inputs_of, events=None, scratch=None):
        for job in jobs:
            if events is not None:
                events("start", job)
            yield job, run_job(job, inputs_of(job.inputs_key), self.threads)


# -- worker processes -------------------------------------------------------------------------


class Processes:
    def __init__(self, workers, threads=None):
        if workers < 1:
            raise ValueError("workers must be >= 1")
        self.workers = workers
        self.threads = threads or max(1, available_cpus() // workers)

    def describe(self):
        return {"engine": "processes", "workers": self.workers, "threads_per_run": self.threads}

    def run(self, jobs, inputs_of, events=None, scratch=None):
        if not jobs:
            return
        if scratch is None:
            folder = Path(tempfile.mkdtemp(prefix="neurohand-inputs-"))
        else:  # an interrupted evaluation's leftovers are overwritten, then removed
            folder = Path(scratch)
            folder.mkdir(parents=True, exist_ok=True)
        # spawn, not fork: a forked copy of a process that has run torch can deadlock in its
        # thread pools, and spawn is what macOS and Windows do anyway
        context = multiprocessing.get_context("spawn")
        todo, results = context.Queue(), context.Queue()
        workers = []
        try:
            _save_inputs(folder, {job.inputs_key for job in jobs}, inputs_of)
            for job in jobs:
                todo.put(job)
            for _ in range(self.workers):
                todo.put(None)
            for _ in range(min(self.workers, len(jobs))):
                args = (todo, results, self.threads, str(folder))
                worker = context.Process(target=_worker, args=args, daemon=True)
                worker.start()
                workers.append(worker)
            by_name = {job.name: job for job in jobs}
            running = {}  # worker pid -> the job it trains
            finished = 0
            while finished < len(jobs):
                try:
                    kind, pid, name, payload = results.get(timeout=1.0)
                except queue.Empty:
                    _check_alive(workers, running)
                    continue
                if kind == "start":
                    running[pid] = by_name[name]
                    if events is not None:
                        events("start", by_name[name])
                    continue
                running.pop(pid, None)
                if kind == "error":
                    raise RunError("%s: %s" % (name, payload))
                finished += 1
                yield by_name[name], payload
        finally:
            for worker in workers:
                if worker.is_alive():
                    worker.terminate()
            for worker in workers:
                worker.join()
            for q in (todo, results):  # jobs no worker will read must not block our exit
                q.cancel_join_thread()
                q.close()
            shutil.rmtree(folder, ignore_errors=True)


def _check_alive(workers, running):
    for worker in workers:
        if worker.exitcode not in (None, 0):
            job = running.get(worker.pid)
            how = (
                "was killed by signal %d (out of memory?)" % -worker.exitcode
                if worker.exitcode < 0
                else "ended with exit code %d" % worker.exitcode
            )
            raise RunError("a worker process %s%s" % (how, " while training " + job.name
                                                      if job else ""))  # fmt: skip


def _key_name(key):
    return "-".join(key)


def _save_inputs(folder, keys, inputs_of):
    """Each input's labels and names, and each distinct X once (the baselines' raw grid is
    one array for both tasks, data.py)."""
    arrays = {}  # id(X) -> (X, file name); X held so that its id stays its own
    for key in sorted(keys):
        inputs, name = inputs_of(key), _key_name(key)
        if id(inputs.X) not in arrays:
            arrays[id(inputs.X)] = (inputs.X, name + ".npy")
            np.save(folder / (name + ".npy"), np.ascontiguousarray(inputs.X))
        np.save(folder / (name + ".y.npy"), inputs.y)
        meta = {"classes": inputs.classes, "channels": inputs.channels, "spec": inputs.spec,
                "X": arrays[id(inputs.X)][1]}  # fmt: skip
        (folder / (name + ".json")).write_text(json.dumps(meta))


def _load_inputs(folder, key, arrays):
    """The inputs of key; arrays: X already mapped in this process, by file name."""
    name = _key_name(key)
    meta = json.loads((folder / (name + ".json")).read_text())
    if meta["X"] not in arrays:  # memory-mapped: shared through the page cache
        arrays[meta["X"]] = np.load(folder / meta["X"], mmap_mode="r")
    return Inputs(arrays[meta["X"]], np.load(folder / (name + ".y.npy")), meta["classes"],
                  meta["channels"], meta["spec"])  # fmt: skip


def _die_with_parent():
    """Linux: this process is killed when the evaluation's process ends, even by SIGKILL,
    so no orphan trains on for nobody."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _worker(todo, results, threads, folder):
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    keep_freed_memory()
    import torch

    torch.set_num_threads(threads)
    folder, loaded, arrays = Path(folder), {}, {}
    while True:
        job = todo.get()
        if job is None:
            return
        results.put(("start", os.getpid(), job.name, None))
        try:
            if job.inputs_key not in loaded:
                loaded[job.inputs_key] = _load_inputs(folder, job.inputs_key, arrays)
            result = run_job(job, loaded[job.inputs_key])
        except Exception as error:  # reported by the parent, which stops the evaluation
            results.put(("error", os.getpid(), job.name, "%s: %s" % (type(error).__name__,
                                                                     error)))  # fmt: skip
            return
        results.put(("done", os.getpid(), job.name, result))


# -- Ray --------------------------------------------------------------------------------------


def _check_reachable(address):
    """RunError at once for a HOST:PORT nobody listens on (Ray itself retries for minutes)."""
    if address in ("auto", "local"):
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=5).close()
    except ValueError:
        raise RunError("--ray takes auto, local or HOST:PORT, not %r" % address) from None
    except OSError as error:
        raise RunError("cannot reach the Ray cluster at %s: %s"
                       % (address, error.strerror or error)) from None  # fmt: skip


class Ray:
    """address: "auto" (the cluster this machine is part of, started with `ray start`), a
    cluster's address (HOST:PORT or ray://HOST:10001), or "local" (a Ray instance started
    for this evaluation on this machine). If Ray is already initialised in this process,
    that instance is used."""

    def __init__(self, address, threads=None, gpus_per_run=None):
        self.address = address
        self.threads = threads or 1
        self.gpus_per_run = gpus_per_run
        self._import()  # the user's mistakes now, before the data are encoded
        _check_reachable(address)

    def describe(self):
        return {"engine": "ray", "address": self.address, "threads_per_run": self.threads}

    @staticmethod
    def _import():
        try:
            import ray
        except ImportError:
            raise RunError("--ray needs Ray: pip install 'neurohand[cluster]'") from None
        return ray

    def _init(self):
        ray = self._import()
        if ray.is_initialized():
            return ray, False
        try:
            if self.address == "local":
                ray.init(include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=self.address, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as error:
            if self.address == "auto" and isinstance(error, ConnectionError):
                raise RunError(
                    "--ray auto: no Ray cluster runs on this machine (start one "
                    "with `ray start --head`, or use --ray local)"
                ) from None
            raise RunError("cannot reach the Ray cluster at %s: %s"
                           % (self.address, str(error).splitlines()[0])) from None  # fmt: skip
        return ray, True

    def _gpus(self, ray, jobs):
        if self.gpus_per_run is not None:
            return self.gpus_per_run
        device = jobs[0].options.get("device", "cpu")
        if device == "cuda" or (device == "auto" and ray.cluster_resources().get("GPU", 0)):
            return 1
        return 0

    def run(self, jobs, inputs_of, events=None, scratch=None):
        if not jobs:
            return
        ray, started = self._init()
        try:
            task = ray.remote(num_cpus=self.threads, num_gpus=self._gpus(ray, jobs))(_ray_run)
            refs = _put_inputs(ray, {job.inputs_key for job in jobs}, inputs_of)
            pending = {}
            for job in jobs:
                x_ref, rest = refs[job.inputs_key]
                pending[task.remote(job, x_ref, rest, self.threads)] = job
                if events is not None:
                    events("submit", job)
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                job = pending.pop(ready[0])
                try:
                    result = ray.get(ready[0])
                except ray.exceptions.RayError as error:
                    raise RunError("%s: %s" % (job.name, str(error).splitlines()[0])) from None
                yield job, result
        finally:
            if started:
                ray.shutdown()


def _put_inputs(ray, keys, inputs_of):
    """{key: (ref of X, the rest of its Inputs)}: each distinct X goes into the object store
    once (Ray then copies it to a node once, however many of its tasks read it)."""
    arrays, refs = {}, {}
    for key in keys:
        inputs = inputs_of(key)
        if id(inputs.X) not in arrays:
            arrays[id(inputs.X)] = (inputs.X, ray.put(inputs.X))
        rest = Inputs(None, inputs.y, inputs.classes, inputs.channels, inputs.spec)
        refs[key] = (arrays[id(inputs.X)][1], rest)
    return refs


def _ray_run(job, X, rest, threads):
    """A Ray task: run_job on the inputs reassembled (Ray resolves X, a top-level argument,
    from the node's object store without copying)."""
    keep_freed_memory()
    inputs = Inputs(X, rest.y, rest.classes, rest.channels, rest.spec)
    return run_job(job, inputs, threads)
