"""The simulated ESP32: the unmodified firmware in the MicroPython unix port (or CPython), in
a work folder of its own, restarted whenever it resets, as the chip reboots.

Each boot k gets HIL_BOOT=k; the firmware's debug spike log (spikes-k.bin) and the clock
record of the simulated crystal (clock-k.json) are the ground truth the HIL compares against.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from neurohand.board import micropython_port
from neurohand.board.firmware_bundle import FIRMWARE

TARGET = Path(__file__).resolve().parent / "target"
RESET_EXIT_CODE = 75  # hil_sim.target.machine.RESET_EXIT_CODE
REBOOT_S = 0.3  # power-on to main.py on an ESP32 is a few hundred ms
STOP_WAIT_S = 2.0  # a stopped firmware exits on its SIGINT (flushing its log) or is killed


def _default_sigint():
    """In the child: SIGINT back to its default. A host started in the background by a shell
    without job control (nohup cmd &, some CI runners) ignores SIGINT, children inherit that,
    and the firmware would then never see the power cut that makes it flush its spike log."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class SimulatedDevice:
    def __init__(self, workdir, world_path, interpreter="micropython", watchdog_s=2.0):
        self.workdir = Path(workdir)
        self.world_path = str(world_path)
        self.interpreter = interpreter
        self.watchdog_s = watchdog_s
        self.boots = 0
        self.resets = 0  # reboots after the first boot, for any reason
        self.crashes = []  # stderr tails of boots that ended otherwise than by a reset
        self.process = None
        self._restart_at = None

    def _command(self):
        if self.interpreter == "micropython":
            exe = micropython_port.find_micropython()
            if exe is None:
                raise FileNotFoundError("micropython not found; " + micropython_port.INSTALL_HINT)
            return [exe, str(FIRMWARE / "main.py")]
        return [sys.executable, str(TARGET / "cpython_boot.py"), str(FIRMWARE)]

    def start(self):
        shared = micropython_port.import_path()  # where `import shared_protocol` finds it
        path = os.pathsep.join([str(TARGET), str(FIRMWARE), shared, str(self.workdir)])
        env = dict(os.environ, HIL_WORLD=self.world_path, HIL_BOOT=str(self.boots))
        env["MICROPYPATH" if self.interpreter == "micropython" else "PYTHONPATH"] = path
        self._stderr = open(self.workdir / ("stderr-%d.txt" % self.boots), "wb")
        self.process = subprocess.Popen(
            self._command(), cwd=self.workdir, env=env, stdin=subprocess.DEVNULL,
            stdout=self._stderr, stderr=subprocess.STDOUT, preexec_fn=_default_sigint,
        )  # fmt: skip
        self.boots += 1

    def reset(self):
        """Cut the power: the firmware stops wherever it is, and boots again shortly."""
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)  # stops it at once; files get flushed
            try:
                self.process.wait(timeout=STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._restart_at = time.monotonic() + REBOOT_S

    def poll(self):
        """Reboot when the firmware reset itself, crashed, or is due after a reset()."""
        if self._restart_at is not None:
            if time.monotonic() >= self._restart_at:
                self._restart_at = None
                self.resets += 1
                self.start()
            return
        code = self.process.poll() if self.process is not None else None
        if code is None:
            return
        if code != RESET_EXIT_CODE:
            self._stderr.flush()
            tail = (self.workdir / ("stderr-%d.txt" % (self.boots - 1))).read_bytes()[-2000:]
            self.crashes.append(tail.decode(errors="replace"))
        self._restart_at = time.monotonic() + REBOOT_S

    def stop(self):
        self._restart_at = None
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if getattr(self, "_stderr", None):
            self._stderr.close()
