"""One hardware-in-the-loop run: the real firmware on the simulated hand, linked over a
pseudo-terminal to the real host receiver, with faults injected; and its scorecard.

Ground truth comes from the simulation, never from the receiver: the firmware's debug spike
log (every spike put on the wire, per boot), the clean byte stream the firmware wrote (before
the line damaged it), and the simulated crystal's clock record.
"""

import json
import os
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from neurohand.link.fastdecode import decode_log
from neurohand.link.receiver import Receiver
from shared_protocol.constants import CMD_STOP, HEADER_SIZE, HELLO
from shared_protocol.messages import unpack_hello
from shared_protocol.reader import FrameReader
from shared_protocol.session import SessionDecoder

from .device import SimulatedDevice
from .faults import parse_faults
from .serial_line import SerialLine
from .traces import FULL_STRETCH_MM, TRACE_RATE_HZ, flex_and_release, write_trace

N_SENSORS = 5
FINGERS = ("thumb", "index", "middle", "ring", "little")
TICK_US = 1000
SAMPLE_RATE_HZ = 150
CLOCK_WARMUP_S = 3.0  # clock error is scored once a session has had this long to align
_PERIOD = 1 << 30  # the simulated crystal's tick counter period


def write_world(work, uart_path, plan, duration, seed, drift_ppm, t0_us, trace=None,
                full_stretch_mm=FULL_STRETCH_MM):  # fmt: skip
    """The world file, stretch trace and firmware config_local of a run, in work. trace:
    (angle_deg, stretch_mm) arrays at TRACE_RATE_HZ, by default flex-and-release cycles;
    full_stretch_mm: the stretch the firmware's calibration takes as full flexion."""
    if trace is None:
        trace = flex_and_release(duration + 5, N_SENSORS, TRACE_RATE_HZ, seed)
    write_trace(work / "trace.bin", *trace)
    world = {
        "t0_us": t0_us,
        "trace": str(work / "trace.bin"),
        "trace_rate_hz": TRACE_RATE_HZ,
        "mux_address": 0x70,
        "sensors": [
            {"channel": i, "address": 0x12, "noise_counts": 1, "seed": seed * 10 + i + 1}
            for i in range(N_SENSORS)
        ],
        "faults": {"nack": plan.nack, "stuck": plan.stuck, "slow_bus": plan.slow_bus},
        "uart": uart_path,
        "scl_pin": 22,
        "drift_ppm": drift_ppm,
        "unique_id": "246f28%06x" % (seed & 0xFFFFFF),
    }
    (work / "world.json").write_text(json.dumps(world))
    full = int(full_stretch_mm * 64)
    calibration = {name: (0, full) for name in FINGERS}
    (work / "config_local.py").write_text(
        "import os\n"
        "UART_ID = 1\n"
        "BOOT_GRACE_MS = 0\n"
        "SEED = %d + int(os.getenv('HIL_BOOT', '0'))\n"
        "SPIKE_LOG_PATH = 'spikes-%%s.bin' %% os.getenv('HIL_BOOT', '0')\n"
        "CALIBRATION = %r\n" % (seed, calibration)
    )
    return work / "world.json"


def _emitted(work, boots):
    """Per boot: (session id, device clock at session start, spikes as (neuron, tick))."""
    out = []
    for k in range(boots):
        path = work / ("spikes-%d.bin" % k)
        data = path.read_bytes() if path.exists() else b""
        if len(data) < 10 or data[:4] != b"NHSL":
            continue
        session, due_us = struct.unpack_from("<HI", data, 4)
        body = data[10 : 10 + (len(data) - 10) // 6 * 6]
        records = np.frombuffer(body, dtype=[("tick", "<u4"), ("neuron", "<u2")])
        clock = json.loads((work / ("clock-%d.json" % k)).read_text())
        out.append((session, due_us, clock, records))
    return out


def _intact_frames(data):
    """The intact frames of a byte stream, as (header + payload) bytes, in order."""
    out = []
    FrameReader(lambda frame_type, seq, body, n: out.append(bytes(body[: HEADER_SIZE + n]))).feed(
        data
    )
    return out


class _FrameSpikes:
    """Listener of a SessionDecoder fed the clean stream's frames: for each frame read as
    SPIKES, (session id, window start, spikes, ticks since its session began, the session's
    index: 0 for the boot's, then one per reset)."""

    def __init__(self, n_frames):
        self.by_frame = [None] * n_frames
        self.frame = 0
        self._session, self._start = None, 0

    def on_hello(self, hello, new_session):
        if new_session:
            self._session, self._start = hello.session, hello.now_ticks

    def on_spikes(self, session_index, window_tick, neurons, ticks):
        self.by_frame[self.frame] = (self._session, window_tick, len(neurons),
                                     window_tick - self._start, session_index)  # fmt: skip


def _latest_s(frames):
    return round(max(f[3] for f in frames) * TICK_US * 1e-6, 3) if frames else None


def _delivery(clean, delivered):
    """What the line let through, from the stream the device wrote and the one the host
    got. Sent frames are matched to delivered ones by content (a serial line keeps order);
    sessions are told apart by the HELLO that opens each in the clean stream.

    Returns (unobservable, intact_spikes): the lost frames no receiver can count, which
    are those before the first frame that arrived, and those after the last frame of
    their session that arrived (the device reset, or the run ended, before a later frame
    of that session got through); and for each SPIKES frame that arrived intact, its entry
    of _FrameSpikes.by_frame."""
    sent = _intact_frames(clean)
    session_of = []
    session, current_id = -1, None
    for frame in sent:
        if frame[0] & 0x0F == HELLO:
            session_id = unpack_hello(frame, HEADER_SIZE, len(frame)).session
            if session_id != current_id:
                session, current_id = session + 1, session_id
        session_of.append(session)
    arrived = []
    j = 0
    for frame in _intact_frames(delivered):
        while j < len(sent) and sent[j] != frame:
            j += 1
        if j == len(sent):
            break
        arrived.append(j)
        j += 1
    last_received = {}
    for j in arrived:
        last_received[session_of[j]] = j
    first = arrived[0] if arrived else len(sent)
    unobservable = sum(
        1 for i in range(len(sent)) if i < first or i > last_received.get(session_of[i], -1)
    )
    spikes = _FrameSpikes(len(sent))
    decoder = SessionDecoder(spikes)
    for i, frame in enumerate(sent):
        spikes.frame = i
        decoder.frame(frame[0] & 0x0F, frame[1], frame, len(frame) - HEADER_SIZE)
    intact_spikes = [spikes.by_frame[j] for j in arrived if spikes.by_frame[j] is not None]
    return unobservable, intact_spikes


def _true_time_s(clock, due_us, session_us):
    """Host time (s) of a device session time, from the simulated crystal's record."""
    start = clock["start_us"]
    unwrapped_due = start + (due_us - start) % _PERIOD
    elapsed = (unwrapped_due + session_us - start) * 1e6 / (1e6 + clock["drift_ppm"])
    return (clock["boot_true_us"] + elapsed) * 1e-6


MEMORY_EVERY_S = 5.0


def _rss_mb(pid="self"):
    """Resident memory of a process in MiB (Linux /proc); None where it cannot be read."""
    try:
        with open("/proc/%s/statm" % pid) as f:
            return round(int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20, 1)
    except (OSError, ValueError, IndexError):
        return None


def _memory_summary(samples):
    """{first, last, max} of each process's resident MiB over the run's samples."""
    out = {}
    for name in ("host", "device"):
        values = [s[name] for s in samples if s[name] is not None]
        out[name] = {"first": values[0], "last": values[-1], "max": max(values)} if values else None
    return out


def run_hil(duration=60.0, interpreter="micropython", faults="", seed=1, baud=921600,
            drift_ppm=25, progress=None, record_dir=None):  # fmt: skip
    """Run the HIL for `duration` seconds; returns the scorecard dict. ValueError for a bad
    fault SPEC; FileNotFoundError when the MicroPython unix port is missing. With record_dir,
    the bytes the device wrote (device.bin), those the host read (host.bin, damaged as the
    plan says) and the device's spike logs are kept there, for `neurohand decode`."""
    plan = parse_faults(faults, duration, N_SENSORS)
    batches = []
    with tempfile.TemporaryDirectory(prefix="neurohand-hil-") as tmp:
        work = Path(tmp)
        line = SerialLine(baud, plan.ber, plan.drop, plan.host_ber, seed).start()
        t0_us = time.monotonic_ns() // 1000
        world = write_world(work, line.device_path, plan, duration, seed, drift_ppm, t0_us)
        device = SimulatedDevice(work, world, interpreter)
        record = None
        if record_dir is not None:
            Path(record_dir).mkdir(parents=True, exist_ok=True)
            record = str(Path(record_dir) / "host.bin")
        receiver = Receiver(line.host_path, baud, record=record, on_batch=batches.append).start()
        device.start()
        resets = list(plan.reset_at)
        last_bytes, quiet_since = 0, time.monotonic()
        memory, memory_at = [], MEMORY_EVERY_S
        try:
            while True:
                now_s = time.monotonic() - t0_us * 1e-6
                if now_s >= duration:
                    break
                if resets and now_s >= resets[0]:
                    resets.pop(0)
                    device.reset()
                device.poll()
                # The watchdog of a firmware that hangs without feeding it: silence on the line.
                sent = len(line.clean)
                if sent != last_bytes:
                    last_bytes, quiet_since = sent, time.monotonic()
                elif time.monotonic() - quiet_since > 2.5 and device.process is not None:
                    device.reset()
                    quiet_since = time.monotonic()
                if now_s >= memory_at:  # memory over the run: a leak shows as growth
                    memory_at += MEMORY_EVERY_S
                    pid = device.process.pid if device.process is not None else None
                    memory.append({"host": _rss_mb(), "device": pid and _rss_mb(pid)})
                if progress is not None:
                    progress(now_s)
                time.sleep(0.05)
            receiver.command(CMD_STOP)
            time.sleep(0.5)  # let the last frames cross the line
        finally:
            device.stop()
            time.sleep(0.2)
            receiver.close()
            line.close()
        if record_dir is not None:
            _keep(work, line, Path(record_dir))
        card = _score(
            work, device, line, receiver, batches, plan, interpreter, duration, drift_ppm, t0_us
        )
        card["memory_mb"] = _memory_summary(memory)
        card["receiver_counters"] = receiver.counters()
        return card


def _keep(work, line, out):
    (out / "device.bin").write_bytes(line.clean_bytes())
    for path in sorted(work.glob("spikes-*.bin")) + sorted(work.glob("clock-*.json")):
        (out / path.name).write_bytes(path.read_bytes())


def _score(work, device, line, receiver, batches, plan, interpreter, duration, drift_ppm, t0_us):
    world_t0_s = t0_us * 1e-6
    emitted = _emitted(work, device.boots)
    truth = {}
    for session, due_us, clock, records in emitted:
        truth[session] = (
            due_us,
            clock,
            set(zip(records["neuron"].tolist(), records["tick"].tolist())),
        )
    spikes_emitted = sum(len(r) for *_, r in emitted)

    received = misattributed = 0
    matched = set()
    latencies = []
    clock_errors = []
    session_start = {}
    for b in batches:
        session_start.setdefault(b.session, b.arrival_s)
        entry = truth.get(b.session_id)
        received += len(b.neuron)
        for neuron, tick in zip(b.neuron.tolist(), b.tick.tolist()):
            key = None
            if entry is not None:
                for t in (tick, tick - 1, tick + 1):
                    if (neuron, t) in entry[2]:
                        key = (b.session_id, neuron, t)
                        break
            if key is None:
                misattributed += 1
            else:
                matched.add(key)
        if entry is None:
            continue
        due_us, clock, _ = entry
        # Latency: from the sample that last shaped the window (the device draws a sample
        # interval's spikes when it takes the sample) to the window's arrival at the host.
        window_end_us = (b.window_tick + b.window_ticks) * TICK_US
        last_sample_us = ((window_end_us - 1) * SAMPLE_RATE_HZ // 1_000_000) * 1e6 / SAMPLE_RATE_HZ
        latencies.append(b.arrival_s - _true_time_s(clock, due_us, last_sample_us))
        if b.window_host_s is not None and b.arrival_s - session_start[b.session] > CLOCK_WARMUP_S:
            true_start = _true_time_s(clock, due_us, b.window_tick * TICK_US)
            clock_errors.append(abs(b.window_host_s - true_start))

    def per_sensor(start, end):
        """Spikes received per finger from windows that began between start and end (s)."""
        counts = np.zeros(N_SENSORS, dtype=int)
        for b in batches:
            entry = truth.get(b.session_id)
            if entry is None or not len(b.neuron):
                continue
            t = _true_time_s(entry[1], entry[0], b.window_tick * TICK_US) - world_t0_s
            if start <= t < end:
                counts += np.bincount(b.neuron // 2, minlength=N_SENSORS)
        return dict(zip(FINGERS, counts.tolist()))

    during_nack = {FINGERS[sensor]: per_sensor(start, end) for sensor, start, end in plan.nack}

    sent = decode_log(line.clean_bytes())[0]
    unobservable, intact = _delivery(line.clean_bytes(), line.delivered_bytes())
    placed = {(b.session_id, b.window_tick) for b in batches}
    unplaced = [f for f in intact if (f[0], f[1]) not in placed]
    counters = receiver.counters()
    resets_seen = counters["resets"]
    sessions_with_spikes = len({b.session for b in batches if len(b.neuron)})
    nacked = {FINGERS[s] for s, _, _ in plan.nack}
    status = receiver.stats.last_status  # the last session's own counts
    return {
        "interpreter": interpreter,
        "duration_s": duration,
        "faults": plan.describe(),
        "spikes_emitted": spikes_emitted,
        "spikes_received": received,
        "spikes_misattributed": misattributed,
        "spikes_lost": spikes_emitted - len(matched),
        "spikes_in_intact_frames": sum(f[2] for f in intact),
        "spikes_unplaced": sum(f[2] for f in unplaced),
        # the latest of them, from the start of their session: after the boot (the
        # receiver has no layout yet: it needs a HELLO) and after a reset (a SESSION does)
        "unplaced_after_boot_until_s": _latest_s([f for f in unplaced if f[4] == 0]),
        "unplaced_after_reset_until_s": _latest_s([f for f in unplaced if f[4] > 0]),
        "frames_sent": sent["frames_ok"],
        "frames_received": counters["frames_ok"],
        "frames_lost_reported": counters["frames_lost"],
        "frames_lost_actual": sent["frames_ok"] - counters["frames_ok"],
        "frames_lost_unobservable": unobservable,
        "crc_errors": counters["crc_errors"],
        "resyncs": counters["resyncs"],
        "bits_flipped": line.bits_flipped,
        "bytes_dropped": line.bytes_dropped,
        "bytes_overrun": line.bytes_overrun,
        "device_boots": device.boots,
        "device_resets": device.resets,
        "resets_recovered": min(resets_seen, max(0, sessions_with_spikes - 1)),
        "sensor_faults_reported": sorted(receiver.stats.faulted),
        "nacked_sensors_reported": sorted(nacked & receiver.stats.faulted),
        "sensor_faults_expected": sorted(nacked),
        "spikes_per_sensor_while_nacking": during_nack,
        "spikes_per_sensor_last_second": per_sensor(duration - 1.0, duration),
        "samples_reported": None if status is None else status.samples,
        "missed_samples_reported": None if status is None else status.missed_samples,
        "max_latency_ms": round(max(latencies) * 1e3, 2) if latencies else None,
        "median_latency_ms": round(float(np.median(latencies)) * 1e3, 2) if latencies else None,
        "clock_error_us_max": round(max(clock_errors) * 1e6, 1) if clock_errors else None,
        "drift_ppm_true": drift_ppm,
        "drift_ppm_estimated": round(receiver.alignment.drift_ppm, 1),
        "firmware_crashes": [
            {"boots": device.crashes.count(tail), "stderr": tail}
            for tail in dict.fromkeys(device.crashes)
        ],
    }
