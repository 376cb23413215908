"""The host receiver over a real pseudo-terminal: handshake, spikes on the host clock, a
device reset, and unplugging (the port disappears, comes back under the same name)."""

import json
import os
import pty
import time

import numpy as np
import pytest

from neurohand.link.clock import ClockAlignment
from neurohand.link.receiver import Receiver
from shared_protocol.constants import (
    AFFERENT_IA,
    AFFERENT_II,
    CMD_HELLO,
    CMD_START,
    COMMAND,
    SENSOR_BENDLABS_1AXIS,
)
from shared_protocol.messages import Hello, unpack_command
from shared_protocol.reader import FrameReader
from shared_protocol.sender import FrameSender, SpikeWindow


class ScriptedBoard:
    """One plug-in of a device: a pty whose slave is reached through `link` (the name the
    receiver opens, as /dev/ttyUSB0 would be), a session id, and frames written on demand."""

    def __init__(self, link, session):
        self.master, slave = pty.openpty()
        self.slave_name = os.ttyname(slave)
        os.close(slave)  # the receiver opens it by name
        if os.path.lexists(link):
            os.unlink(link)
        os.symlink(self.slave_name, link)
        self.link = link
        self.sender = FrameSender(lambda buf, n: os.write(self.master, bytes(buf[:n])))
        sensors = [(SENSOR_BENDLABS_1AXIS, 0, "thumb")]
        neurons = [(0, AFFERENT_IA), (0, AFFERENT_II)]
        self.hello = Hello(session, 0, 1000, 20, (0, 1, 0), 150000, b"test", sensors, neurons, [])
        self.window = SpikeWindow(2, 20)
        self.commands = []
        self._reader = FrameReader(self._on_frame)
        os.set_blocking(self.master, False)

    def _on_frame(self, frame_type, seq, body, n):
        if frame_type == COMMAND:
            self.commands.append(unpack_command(body, 2, 2 + n)[0])

    def read_commands(self):
        try:
            self._reader.feed(os.read(self.master, 4096))
        except (BlockingIOError, OSError):
            pass
        return self.commands

    def send_windows(self, first, count):
        for w in range(first, first + count):
            self.window.clear()
            self.window.add(0, 3)
            self.window.add(1, 11)
            self.sender.send_spikes(20 * w, self.window)

    def unplug(self):
        os.close(self.master)
        os.unlink(self.link)

    def handshake(self):
        """Answer the receiver's handshake: it asks for a HELLO; once it has one, it sends
        START."""
        assert _wait(lambda: CMD_HELLO in self.read_commands())
        self.sender.send_hello(self.hello)
        assert _wait(lambda: CMD_START in self.read_commands())


def _wait(predicate, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.fixture
def link(tmp_path):
    return str(tmp_path / "ttyHAND")


def test_handshake_spikes_reset_and_unplug(link):
    board = ScriptedBoard(link, session=0x1111)
    batches = []
    receiver = Receiver(link, on_batch=batches.append).start()
    try:
        board.handshake()
        board.send_windows(0, 5)
        assert _wait(lambda: len(batches) == 5)
        assert [b.neuron.tolist() for b in batches] == [[0, 1]] * 5
        assert batches[2].tick.tolist() == [43, 51]

        # The board resets: a new session with a new id, seq from 0.
        board.sender.seq = 0
        board.hello.session = 0x2222
        board.sender.send_hello(board.hello)
        board.send_windows(0, 3)
        assert _wait(lambda: len(batches) == 8)
        assert {b.session_id for b in batches[5:]} == {0x2222}
        assert receiver.stats.resets == 1

        # Unplugged mid-stream: the port vanishes. Nothing crashes; the loss is counted.
        board.unplug()
        assert _wait(lambda: receiver.stats.disconnects == 1)
        time.sleep(0.6)  # a few failed reopen attempts while the port is gone

        # Plugged back in: the same name, a new pty, a board that booted again.
        board = ScriptedBoard(link, session=0x3333)
        assert _wait(lambda: receiver.stats.connects == 2)
        assert _wait(lambda: CMD_HELLO in board.read_commands())
        board.sender.send_hello(board.hello)
        board.send_windows(0, 4)
        assert _wait(lambda: len(batches) == 12)
        assert {b.session_id for b in batches[8:]} == {0x3333}
        counters = receiver.counters()
        assert counters["resets"] == 2 and counters["frames_lost"] == 0
    finally:
        receiver.close()
        board.unplug()


def test_a_reset_whose_hello_was_lost_is_asked_for_at_once(link):
    """The board resets and its HELLO is lost: the new session's windows restart from tick
    0, which the receiver cannot place; it asks for a HELLO within a fraction of a second
    (not the device's 10 s repeat), again with a back-off while none comes, and places the
    session's spikes from the HELLO on."""
    board = ScriptedBoard(link, session=0x1111)
    batches = []
    receiver = Receiver(link, on_batch=batches.append).start()
    try:
        board.handshake()
        board.send_windows(100, 5)
        assert _wait(lambda: len(batches) == 5)
        board.commands.clear()
        board.sender.seq = 0
        board.hello.session = 0x2222  # reset; its HELLO never arrives
        t0 = time.monotonic()
        board.send_windows(0, 2)
        assert _wait(lambda: CMD_HELLO in board.read_commands(), timeout=2.0)
        asked_after_s = time.monotonic() - t0
        for _ in range(6):  # still nothing it can place: it asks again, backing off
            board.send_windows(2, 1)
            time.sleep(0.1)
        asks = board.read_commands().count(CMD_HELLO)
        board.sender.send_hello(board.hello)
        board.send_windows(10, 3)
        assert _wait(lambda: {b.session_id for b in batches[-3:]} == {0x2222})
        assert receiver.stats.resets == 1
    finally:
        receiver.close()
        board.unplug()
    assert asked_after_s < 1.0  # at once (the device repeats its HELLO every 10 s)
    assert 2 <= asks <= 6  # 0.1, 0.2, 0.4 s apart: more than once, not at every frame


def test_record_keeps_every_byte(link, tmp_path):
    board = ScriptedBoard(link, session=0x4444)
    log = tmp_path / "raw.log"
    receiver = Receiver(link, record=str(log)).start()
    try:
        assert _wait(lambda: CMD_HELLO in board.read_commands())
        board.sender.send_hello(board.hello)
        board.send_windows(0, 10)
        assert _wait(lambda: receiver.counters()["frames_ok"] == 11)
    finally:
        receiver.close()
        board.unplug()
    from shared_protocol.session import decode_log

    counters, session, neuron, tick, _ = decode_log(log.read_bytes())
    assert counters["frames_ok"] == 11 and counters["spikes"] == 20


def test_clock_alignment_recovers_offset_and_drift():
    rng = np.random.default_rng(3)
    alignment = ClockAlignment()
    offset, ppm = 1234.5, 30.0
    # A ping every 0.5 s for 2 min; the device runs 30 ppm fast; each direction of the
    # round trip is delayed 0.2 ms plus an exponential wait of 1 ms mean (queues, USB frames).
    for k in range(240):
        device_us = k * 500_000
        true_host = offset + device_us * 1e-6 / (1 + ppm * 1e-6)
        up, down = 0.0002 + rng.exponential(0.001, 2)
        alignment.add_ping(true_host - up, true_host + down, device_us)
    assert alignment.drift_ppm == pytest.approx(ppm, abs=3)
    at_us = 120_000_000
    want = offset + at_us * 1e-6 / (1 + ppm * 1e-6)
    assert float(alignment.to_host(at_us)) == pytest.approx(want, abs=0.0005)
    assert alignment.uncertainty_s < 0.001


@pytest.mark.parametrize("wild_us", [10_000_000, -3_000_000, 2**32 - 1])
def test_clock_alignment_ignores_pings_that_do_not_fit(wild_us):
    """A few answers with quick round trips but wrong device times (placed in the wrong
    session, or garbled past the CRC): the drift stays within 50 ppm of the truth."""
    rng = np.random.default_rng(4)
    alignment = ClockAlignment()
    offset, ppm = 50.0, 25.0
    for k in range(120):
        device_us = k * 500_000
        true_host = offset + device_us * 1e-6 / (1 + ppm * 1e-6)
        up, down = 0.0002 + rng.exponential(0.001, 2)
        if k in (30, 31, 77):
            device_us = max(0, device_us + wild_us)
            up = down = 0.0001  # the quickest round trips of all: the fit would keep them
        alignment.add_ping(true_host - up, true_host + down, device_us)
    assert alignment.drift_ppm == pytest.approx(ppm, abs=50)


@pytest.mark.slow
def test_receive_command_reports_and_records(link, tmp_path, capsys):
    """`neurohand receive` against a board that answers the handshake and streams 1 s of
    windows: JSON lines per second, a summary, and a byte log that decodes."""
    import threading

    from neurohand.cli import main

    board = ScriptedBoard(link, session=0x5555)
    stop = threading.Event()

    def serve():
        assert _wait(lambda: CMD_HELLO in board.read_commands() or stop.is_set())
        board.sender.send_hello(board.hello)
        for w in range(50):  # 1 s of 20 ms windows, in real time
            board.send_windows(w, 1)
            time.sleep(0.02)

    server = threading.Thread(target=serve, daemon=True)
    server.start()
    log = tmp_path / "receive.log"
    try:
        assert (
            main(["receive", "--port", link, "--duration", "2.2", "--json", "--record", str(log)])
            == 0
        )
    finally:
        stop.set()
        server.join(timeout=5)
        board.unplug()
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    summary = lines[-1]
    assert summary["summary"] and summary["frames_ok"] == 51 and summary["frames_lost"] == 0
    assert summary["spikes"] == 100
    per_second = lines[:-1]
    assert len(per_second) >= 2 and set(per_second[0]["rate_hz_per_neuron"]) == {"Ia", "II"}
    assert main(["decode", str(log), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["spikes"] == 100


def test_receive_on_a_missing_port_is_one_clear_line(capsys):
    from neurohand.cli import main

    assert main(["receive", "--port", "/dev/neurohand-no-such-port"]) == 2
    err = capsys.readouterr().err
    assert "cannot open /dev/neurohand-no-such-port" in err and err.count("\n") == 1


@pytest.mark.slow
@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGKILL"])
def test_a_killed_capture_keeps_every_byte_it_read(link, tmp_path, signal_name):
    """`neurohand receive --record` in its own process, fed 24,000 bytes of frames on a
    pseudo-terminal, killed 1 s after they end: the log holds every byte, and SIGTERM ends
    it as Ctrl-C does, with its summary and exit status 0."""
    import signal
    import subprocess
    import sys

    board = ScriptedBoard(link, session=0x6666)
    log = tmp_path / "capture.log"
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from neurohand.cli import main; sys.exit(main())",
         "receive", "--port", link, "--record", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert _wait(lambda: CMD_HELLO in board.read_commands(), timeout=20)
        sent = 0
        w = 0
        while sent < 24_000:
            board.window.clear()
            for t in range(0, 20, 2):
                board.window.add(0, t)
                board.window.add(1, t + 1)
            sent += board.sender.send_spikes(20 * w, board.window)
            w += 1
            time.sleep(0.002)
        time.sleep(1.0)
        proc.send_signal(getattr(signal, signal_name))
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        board.unplug()
    assert log.stat().st_size == sent
    if signal_name == "SIGTERM":
        assert proc.returncode == 0, err
        assert "summary: " in out and "frames_ok %d" % w in out


@pytest.mark.parametrize("duration", ["-1", "0", "nan", "inf"])
def test_receive_refuses_a_duration_that_is_no_time(duration, capsys):
    from neurohand.cli import main

    assert main(["receive", "--port", "/dev/null", "--duration", duration]) == 2
    assert "--duration must be a positive number" in capsys.readouterr().err
