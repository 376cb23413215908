"""Hardware in the loop: the unmodified firmware in the MicroPython unix port (and CPython) on
the simulated hand, over a pseudo-terminal to the host receiver, clean and with faults.

The runs are short (the 60 s must-show runs are `neurohand hil`, see the README); what is
asserted is exact accounting, never speed."""

import json

import pytest

from hil_sim.run import run_hil
from neurohand.cli import main

pytestmark = [pytest.mark.slow, pytest.mark.hil]
FAULTS = "ber=1e-4,drop=1e-3,reset_at=6,nack_sensor=3"


@pytest.fixture(scope="module")
def clean_run():
    return run_hil(duration=8, seed=11)


@pytest.fixture(scope="module")
def fault_run():
    return run_hil(duration=16, faults=FAULTS, seed=12)


def test_clean_run_delivers_every_spike(clean_run):
    r = clean_run
    assert r["interpreter"] == "micropython"
    assert r["firmware_crashes"] == []
    assert r["spikes_emitted"] > 5000  # the flex-and-release trace drives every finger
    assert r["spikes_received"] == r["spikes_emitted"]
    assert r["spikes_misattributed"] == 0
    assert r["frames_received"] == r["frames_sent"] > 0
    assert r["frames_lost_reported"] == r["frames_lost_actual"] == 0
    assert r["crc_errors"] == 0 and r["resets_recovered"] == 0
    assert r["sensor_faults_reported"] == []


def test_clean_run_aligns_the_drifting_clock(clean_run):
    # The simulated crystal runs 25 ppm fast; spike times on the host clock stay within a
    # couple of milliseconds of the truth (a bound on correctness, not on speed).
    assert clean_run["clock_error_us_max"] < 5000
    assert clean_run["max_latency_ms"] is not None


def test_faults_are_survived_and_accounted(fault_run):
    r = fault_run
    assert r["firmware_crashes"] == []
    assert r["bits_flipped"] > 0 and r["bytes_dropped"] > 0
    assert r["crc_errors"] > 0
    assert r["spikes_misattributed"] == 0  # damage loses spikes, never invents or moves them
    assert 0 < r["spikes_received"] < r["spikes_emitted"]
    # Every loss a receiver can know of is reported, exactly.
    assert r["frames_lost_reported"] == r["frames_lost_actual"] - r["frames_lost_unobservable"]
    assert r["frames_lost_actual"] > 0
    assert r["device_resets"] == 1 and r["resets_recovered"] == 1


def test_every_spike_of_an_intact_frame_is_placed_but_those_before_a_session(fault_run):
    r = fault_run
    assert r["spikes_received"] == r["spikes_in_intact_frames"] - r["spikes_unplaced"]
    assert r["unplaced_after_reset_until_s"] is None or r["unplaced_after_reset_until_s"] < 2


# The heavier line: one bit in 1000 flipped and one byte in 100 dropped, so one HELLO
# in 17 arrives intact and a SESSION frame three times in five. The reset comes at 12 s so
# that the first session (a HELLO, asked for every 100 ms) is in before it but in one run in
# a thousand; after it, SESSION frames follow the new session. The run goes on 18 s after
# the reset: the drift is fitted afresh in each session, and 8 s of pings on this line once
# gave an estimate 62 ppm off (18 s: within 13 ppm in every run seen).
HEAVY_FAULTS = "ber=1e-3,drop=1e-2,reset_at=12,nack_sensor=2"


def test_a_heavier_line_loses_no_session_and_counts_every_loss():
    r = run_hil(duration=30, faults=HEAVY_FAULTS, seed=15)
    assert r["firmware_crashes"] == [] and r["spikes_misattributed"] == 0
    assert r["device_resets"] == 1 and r["resets_recovered"] == 1
    assert r["frames_lost_reported"] == r["frames_lost_actual"] - r["frames_lost_unobservable"]
    assert abs(r["drift_ppm_estimated"] - r["drift_ppm_true"]) <= 50
    assert r["spikes_received"] == r["spikes_in_intact_frames"] - r["spikes_unplaced"]
    assert r["unplaced_after_reset_until_s"] is None or r["unplaced_after_reset_until_s"] < 2
    assert r["sensor_faults_reported"] == ["middle"]


def test_a_nacking_sensor_is_reported_and_the_others_stream(fault_run):
    r = fault_run
    assert r["sensor_faults_reported"] == ["ring"] == r["sensor_faults_expected"]
    during = r["spikes_per_sensor_while_nacking"]["ring"]
    assert during["ring"] == 0
    assert all(during[f] > 100 for f in ("thumb", "index", "middle", "little"))


def test_the_firmware_runs_under_cpython_too():
    r = run_hil(duration=4, interpreter="cpython", seed=13)
    assert r["interpreter"] == "cpython" and r["firmware_crashes"] == []
    assert r["spikes_received"] == r["spikes_emitted"] > 0
    assert r["spikes_misattributed"] == 0


def test_hil_command_json_and_record(tmp_path, capsys):
    record = tmp_path / "rec"
    assert main(["hil", "--duration", "3", "--json", "--record", str(record)]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in (
        "interpreter", "spikes_emitted", "spikes_received", "spikes_misattributed",
        "frames_sent", "frames_received", "frames_lost_reported", "frames_lost_actual",
        "crc_errors", "resets_recovered", "sensor_faults_reported", "max_latency_ms",
        "clock_error_us_max",
    ):  # fmt: skip
        assert key in result
    # The recorded host stream decodes to the same spikes with `neurohand decode`.
    assert main(["decode", str(record / "host.bin"), "--json"]) == 0
    decoded = json.loads(capsys.readouterr().out)
    assert decoded["spikes"] == result["spikes_received"]
    assert (record / "device.bin").stat().st_size > 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["hil", "--faults", "bogus=1"], "unknown fault 'bogus'"),
        (["hil", "--faults", "ber=2"], "ber"),
        (["hil", "--duration", "0"], "--duration must be a positive finite number"),
        (["hil", "--duration", "inf"], "--duration must be a positive finite number"),
        (["hil", "--baud", "0"], "--baud must be at least 1200"),
        (["hil", "--drift-ppm", "nan"], "--drift-ppm must be within"),
        (["hil", "--faults", "slow_bus=abc"], "slow_bus=abc: expected US[@START-END]"),
        (["run", "--sim", "--model", "m.pt", "--duration", "0"], "--duration must be"),
        (["run", "--sim", "--model", "m.pt", "--duration", "inf"], "--duration must be"),
        (["record", "--sim", "--label", "mug", "--out", "x", "--duration", "0"], "--duration"),
        (
            ["record", "--sim", "--label", "unicorn:top", "--out", "/tmp/nh-x"],
            "the simulated hand grasps",
        ),
    ],
)
def test_hil_run_and_record_user_mistakes_are_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_a_stuck_bus_is_clocked_free():
    # A slave holds SDA low at 2 s: every sensor read fails until the firmware clocks SCL
    # (I2C bus recovery); then all five stream again and nothing is lost on the link.
    r = run_hil(duration=6, faults="stuck_bus=2", seed=14)
    assert r["firmware_crashes"] == [] and r["device_resets"] == 0
    assert sorted(r["sensor_faults_reported"]) == ["index", "little", "middle", "ring", "thumb"]
    assert r["spikes_received"] == r["spikes_emitted"] > 0
    assert r["spikes_misattributed"] == 0
    # A faulted sensor's afferents are silent; back, each fires as in the same world without
    # the fault (spindles have no resting discharge, so the clean run is the yardstick).
    clean = run_hil(duration=6, seed=14)["spikes_per_sensor_last_second"]
    for sensor, n in r["spikes_per_sensor_last_second"].items():
        assert n > 0 and n >= clean[sensor] / 2, (sensor, n, clean[sensor])


def test_an_overloaded_device_reports_the_samples_it_missed():
    """Every bus transfer 2 ms slower for 3 s: a sample step takes 30 ms, five slots, so the
    device falls behind, skips the slots it is late for (carrying the spike trains through
    them) and counts them; every spike it sends still arrives at its own time."""
    r = run_hil(duration=8, faults="slow_bus=2000@2-5", seed=13)
    assert r["firmware_crashes"] == []
    assert r["spikes_lost"] == 0 and r["spikes_misattributed"] == 0
    # Of the 450 slots of the slow 3 s, a 30 ms step takes about one in five (some 100) and
    # misses the rest; all the others are taken.
    assert 270 < r["missed_samples_reported"] < 430


def test_clean_runs_miss_almost_no_samples(clean_run):
    # The device process shares this machine's cores: a stall of a whole 6.7 ms slot is rare
    # but possible, and the device would count it; none beyond that.
    assert clean_run["missed_samples_reported"] <= 0.01 * clean_run["samples_reported"]


def test_status_lines_say_how_many_samples_the_device_missed(capsys):
    import io

    from neurohand.cli.receive import _print_text
    from neurohand.cli.run import Printer

    esp32 = {"rate_hz": 50, "crc_errors": 0, "frames_lost": 0, "resets": 0, "faulted": [],
             "lost": False, "missed_samples": 821}  # fmt: skip
    out = io.StringIO()
    Printer(out=out)("status", {"t": 12.0, "esp32": esp32})
    assert "missed 821 samples" in out.getvalue()
    line = {"t_s": 1.0, "rate_hz_per_neuron": {}, "frames_ok": 5, "frames_lost": 0,
            "crc_errors": 0, "resyncs": 0, "resets": 0, "disconnects": 0, "sensors": {},
            "device": {"samples": 10, "missed_samples": 3, "spikes": 1, "queue_overflows": 0},
            "clock_offset_s": None, "clock_drift_ppm": 0.0}  # fmt: skip
    _print_text(line)
    assert "device missed 3 samples" in capsys.readouterr().out
