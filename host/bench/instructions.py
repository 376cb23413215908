"""Instructions the MicroPython unix port executes, counted by valgrind's callgrind.

A count does not move with the machine's load, as a time does. Counting a script at two
sizes and taking the difference leaves the cost of the extra iterations alone (start-up and
imports cancel). callgrind also says where the instructions ran: in the interpreter's own
code (the VM and runtime: lookups, calls, objects), or in machine code that MicroPython
emitted at run time for @native and @viper functions, which lies in no binary on disk
(callgrind's object "???").
"""

import shutil
import subprocess
import tempfile
from pathlib import Path

VALGRIND_HINT = "valgrind not found (apt install valgrind): instruction counts skipped"


def available():
    return bool(shutil.which("valgrind") and shutil.which("callgrind_annotate"))


def _annotate(out_file):
    """(all instructions, instructions in run-time emitted code) of a callgrind file."""
    text = subprocess.run(
        ["callgrind_annotate", "--threshold=100", str(out_file)],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    total = emitted = 0
    for line in text.splitlines():
        fields = line.split()
        if len(fields) < 3 or not fields[0][0].isdigit():
            continue
        count = int(fields[0].replace(",", ""))
        if "PROGRAM TOTALS" in line:
            total = count
        elif line.rstrip().endswith("[???]"):
            emitted += count
    return total, emitted


def count(run, *args):
    """run(*args, wrapper=...) runs a unix-port script; returns its (instructions, emitted)."""
    with tempfile.TemporaryDirectory(prefix="neurohand-callgrind-") as tmp:
        out_file = Path(tmp) / "callgrind.out"
        run(*args, wrapper=("valgrind", "--tool=callgrind", "--callgrind-out-file=%s" % out_file))
        return _annotate(out_file)


def per_iteration(run, make_args, small, large):
    """(instructions, emitted) per iteration: count(make_args(large)) - count(make_args(small)),
    divided by large - small."""
    big = count(run, *make_args(large))
    little = count(run, *make_args(small))
    return tuple((b - s) / (large - small) for b, s in zip(big, little))
