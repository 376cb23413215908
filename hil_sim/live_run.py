"""The simulated hand live: the real firmware in the MicroPython unix port on its simulated
I2C bus (stretch from a SimulatedHand's grasps), its UART a pseudo-terminal through the
serial line, and the emulated OptoForce DAQ and skin adapter on pseudo-terminals of their own,
all playing the same schedule of grasps in real time. The host reads the three ports exactly
as it reads the real hand's.
"""

import tempfile
import threading
import time
from pathlib import Path

from neurohand.layout import SKIN_CELL_IDS

from .device import SimulatedDevice
from .faults import parse_faults
from .live_hand import STRETCH_FULL_MM
from .optoforce import EmulatedOptoForce
from .run import N_SENSORS, write_world
from .serial_line import SerialLine
from .skin import EmulatedSkin


class SimulatedHandLink:
    """Context manager: starts everything; `ports` are the host's ends (esp32, optoforce,
    skin). faults: a hil_sim.faults SPEC for the ESP32's line and sensors."""

    def __init__(self, hand, seed=1, interpreter="micropython", faults="", baud=921600,
                 drift_ppm=25):  # fmt: skip
        self.hand = hand
        self.seed, self.interpreter, self.baud, self.drift_ppm = seed, interpreter, baud, drift_ppm
        self.plan = parse_faults(faults, hand.duration_s, N_SENSORS)
        self._stop = threading.Event()

    def __enter__(self):
        try:
            return self._start()
        except BaseException:
            self.__exit__()  # whatever had started stops; the work folder goes
            raise

    def _start(self):
        self.line = self.device = self.optoforce = self.skin = self._keeper = None
        self._tmp = tempfile.TemporaryDirectory(prefix="neurohand-live-")
        work = Path(self._tmp.name)
        self.line = SerialLine(self.baud, self.plan.ber, self.plan.drop, self.plan.host_ber,
                               self.seed).start()  # fmt: skip
        trace = self.hand.stretch_trace()  # built before the origin: it takes a while
        # One origin for every source: the firmware plays the stretch trace from t0_us, and
        # the DAQ and skin are started with it as their device time 0 (not their own start,
        # which comes later), so the three streams show the hand's schedule at the same time.
        t0_us = time.monotonic_ns() // 1000
        world = write_world(work, self.line.device_path, self.plan, self.hand.duration_s,
                            self.seed, self.drift_ppm, t0_us, trace=trace,
                            full_stretch_mm=STRETCH_FULL_MM)  # fmt: skip
        self.device = SimulatedDevice(work, world, self.interpreter)
        self.origin_s = t0_us * 1e-6
        self.optoforce = EmulatedOptoForce(lambda t: self.hand.fingertip(t), seed=self.seed)
        self.skin = EmulatedSkin({c: self.hand.skin_replay(c) for c in SKIN_CELL_IDS},
                                 seed=self.seed)  # fmt: skip
        self.device.start()
        self.optoforce.start(t0=self.origin_s)
        self.skin.start(t0=self.origin_s)
        self._keeper = threading.Thread(target=self._keep, name="hil-live", daemon=True)
        self._keeper.start()
        return self

    @property
    def ports(self):
        return {"esp32": self.line.host_path, "optoforce": self.optoforce.port,
                "skin": self.skin.port}  # fmt: skip

    def _keep(self):
        resets = sorted(self.plan.reset_at)
        unplugs = sorted(self.plan.unplug, key=lambda u: u[1])
        while not self._stop.is_set():
            now = time.monotonic() - self.origin_s
            if resets and now >= resets[0]:
                resets.pop(0)
                self.device.reset()
            while unplugs and now >= unplugs[0][1]:
                getattr(self, unplugs.pop(0)[0]).unplug()
            self.device.poll()
            time.sleep(0.05)

    def __exit__(self, *exc):
        self._stop.set()
        if self._keeper is not None:
            self._keeper.join(timeout=2)
        for part in (self.optoforce, self.skin, self.device):
            if part is not None:
                part.stop()
        if self.line is not None:
            self.line.close()
        self._tmp.cleanup()
