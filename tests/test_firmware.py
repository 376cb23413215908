"""The firmware's own modules in the MicroPython unix port: drivers against the simulated
chips, fault isolation, the spindle encoder's rates and spike statistics, the drift-free
schedule and the allocation-free hot path (checks in firmware_checks.py)."""

import json
import math

import pytest
from conftest import ROOT, TESTS

from neurohand.bench.firmware import device_script, run_on_board
from neurohand.encoders.spindle import DEFAULT_PARAMS
from shared_protocol.constants import SENSOR_FAULTED, SENSOR_OK

FIRMWARE = ROOT / "firmware"


@pytest.fixture(scope="module")
def firmware_check(run_micropython):
    def check(name, *args):
        proc = run_micropython(
            TESTS / "firmware_checks.py", name, *args, extra_path=[FIRMWARE, ROOT]
        )
        assert proc.returncode == 0, proc.stderr + proc.stdout
        return json.loads(proc.stdout.strip().splitlines()[-1])

    return check


def test_a_long_runs_trace_is_read_without_loading_it(firmware_check, tmp_path):
    """A 700 s stretch trace (3.5 MB, more than the unix port's heap) is read a block at a
    time, and gives what CPython reads from it, at the ends, inside and between samples."""
    from hil_sim.target.world import Trace
    from hil_sim.traces import TRACE_RATE_HZ, flex_and_release, write_trace

    path = tmp_path / "trace.bin"
    write_trace(path, *flex_and_release(700.0))
    times = ["-1", "0", "0.0021", "1.5", "351.2345", "650.004", "699.999", "700", "800"]
    out = firmware_check("trace", str(path), "5", str(TRACE_RATE_HZ), *times)
    want = Trace(str(path), 5, TRACE_RATE_HZ)
    assert out["samples"] == want.n_samples == 700 * TRACE_RATE_HZ + 1
    expected = [v for x in times for f in range(5) for v in want.at(f, float(x))]
    assert [v for pair in out["values"] for v in pair] == pytest.approx(expected, abs=1e-9)
    assert out["heap_free"] > 0


def test_drivers_read_the_simulated_chips(firmware_check):
    out = firmware_check("drivers")
    assert out["mask"] == [1, 2, 4, 8, 16]  # the mux routes exactly one channel
    assert out["device_id"] == [1] * 5
    assert out["polled"] == [True] * 5  # setup put each sensor in polled angle+stretch mode
    # Sources give angle 10k + 0.5 deg and stretch 2k + 0.25 mm; the wire unit is 1/64.
    assert out["angle_raw"] == [(10 * k + 0.5) * 64 for k in range(5)]
    assert out["stretch_raw"] == [(2 * k + 0.25) * 64 for k in range(5)]
    assert out["empty_channel"] == "OSError 19"  # ENODEV: nobody ACKs on an empty channel


def test_cords_on_one_adc_read_their_own_inputs(firmware_check):
    out = firmware_check("drivers")
    for row in out["shared_cord_volts"]:
        assert row == pytest.approx([0.5, 1.25, 2.0, 3.5], abs=2e-4)
    assert out["own_cord_volts"] == pytest.approx([2.0] * 3, abs=2e-4)


def test_the_sample_loop_reads_a_mixed_hand_and_isolates_a_nacking_sensor(firmware_check):
    out = firmware_check("bank")
    runs = out["runs"]

    def expected(run):  # Finger.sample's normalised length, Q12
        return [((raw - rest) << 12) // (full - rest)
                for raw, (rest, full) in zip(run["raws"], out["calibration"])]  # fmt: skip

    for run in runs[1:3]:  # every sensor answering (the cords' first conversion is done)
        assert run["answered"] == 5 and run["present"] == [1] * 5
        assert run["lengths"] == expected(run)
        assert run["raws"][:3] == [64 * (5 + k) for k in range(3)]
    nacking = runs[3:5]
    for run in nacking:
        assert run["present"] == [1, 0, 1, 1, 1] and run["states"][1] == SENSOR_FAULTED
        ok = [i for i in range(5) if i != 1]
        assert [run["lengths"][i] for i in ok] == [expected(run)[i] for i in ok]
    back = runs[5:7]
    assert back[0]["present"] == [1] * 5 and back[0]["states"] == [SENSOR_OK] * 5
    assert back[1]["lengths"] == expected(back[1])
    cut = runs[7]  # the thumb's bus failed after its first packet: no reading, faulted
    assert cut["present"] == [0, 1, 1, 1, 1] and cut["states"][0] == SENSOR_FAULTED


def test_a_nacking_sensor_is_isolated_backed_off_and_recovered(firmware_check):
    out = firmware_check("faults")
    ok = out["ok_counts"]
    assert ok[3] == 0 and out["faulted"] and out["fault_events"] == 1
    assert all(n >= 580 for i, n in enumerate(ok) if i != 3)  # the others kept reading
    # The fault at the first sample, then retries after 100, 200, 400, 800, 800 ... ms: each
    # at the first sample (7 ms apart) once the back-off has run out.
    gaps = [b - a for a, b in zip(out["retry_times"], out["retry_times"][1:])]
    backoffs = [100, 200, 400] + [800] * (len(gaps) - 3)
    assert len(gaps) >= 6
    assert all(b <= g < b + 7 for g, b in zip(gaps, backoffs))
    assert out["state_after"] == "ok"
    assert out["recovered_after_samples"] is not None
    assert out["recovered_after_samples"] * 7 <= 800 + 7  # within one back-off of the fix
    assert out["lengths_q12"][3] == (5 + 3) * 64 * 4096 // 640


def _prochazka(length, config):
    stretch_mm = length * config["excursion_mm"]
    ia = config["ia_base_hz"] + config["ia_length_hz_per_mm"] * stretch_mm
    ii = config["ii_base_hz"] + config["ii_length_hz_per_mm"] * stretch_mm
    return ia, ii


SPINDLE = DEFAULT_PARAMS  # firmware/config.py's, the ones the checks run with


def test_spindle_static_rates_follow_the_model(firmware_check):
    out = firmware_check("spindle_rates")
    for length, ia, ii in out["static"]:
        want_ia, want_ii = _prochazka(length, SPINDLE)
        assert ia == pytest.approx(want_ia, abs=0.1)
        assert ii == pytest.approx(want_ii, abs=0.1)


def test_spindle_ia_codes_velocity_and_ii_does_not(firmware_check):
    out = firmware_check("spindle_rates")
    # A ramp of half the length per second: v = 10 mm/s, Ia gains 4.3 * 10 ** 0.6 Hz.
    velocity = 0.5 * SPINDLE["excursion_mm"]
    assert out["velocity_q8"] / 256 == pytest.approx(velocity, rel=0.03)
    length = 0.5 * 149 / 150
    want_ia, want_ii = _prochazka(length, SPINDLE)
    ia, ii = out["ramp_end"]
    assert ia == pytest.approx(want_ia + SPINDLE["ia_velocity_gain"] * velocity**0.6, abs=0.5)
    assert ii == pytest.approx(want_ii, abs=0.1)


def test_spindle_spikes_are_poisson_at_the_model_rate(firmware_check):
    out = firmware_check("spindle_poisson", 1, 60)
    for count, rate, isi in zip(out["counts"], out["rates_hz"], out["isi"]):
        expected = rate * out["duration_s"]
        assert abs(count - expected) < 4 * math.sqrt(expected)
        # A Poisson train: exponential intervals, coefficient of variation 1 (the 1 ms
        # tick rounds the intervals, which matters little at these rates).
        assert isi["cv"] == pytest.approx(1.0, abs=0.05)
        assert isi["mean_isi_ms"] == pytest.approx(1000 / rate, rel=0.05)


def test_spindle_spikes_are_seedable(firmware_check):
    a = firmware_check("spindle_poisson", 7, 1)
    b = firmware_check("spindle_poisson", 7, 1)
    c = firmware_check("spindle_poisson", 8, 1)
    assert a["first"] == b["first"]
    assert a["first"] != c["first"]


def test_exponential_draws_have_unit_mean_and_variance(firmware_check):
    out = firmware_check("exp_moments", 200_000)
    assert out["mean"] == pytest.approx(1.0, abs=0.01)
    assert out["var"] == pytest.approx(1.0, abs=0.03)


@pytest.mark.parametrize("rate_mhz, slots", [(150_000, 540_000), (149_999, 1000), (7, 3)])
def test_schedule_accumulates_no_error(firmware_check, rate_mhz, slots):
    out = firmware_check("schedule", rate_mhz, slots)
    # An hour at 150 Hz ends exactly on the hour; odd rates stay within the last microsecond.
    assert out["total_us"] == out["exact_us"]
    assert out["session_us"] == out["exact_us"]
    if out["due_moved_us"] is not None:
        assert out["due_moved_us"] == out["exact_us"]


def test_encoder_hot_path_allocates_nothing(firmware_check):
    assert firmware_check("alloc", 3000)["heap_bytes"] == 0


# SHA-256 of every byte the firmware writes in N sample steps on the benchmark's fake bus
# (seed 1), recorded from the firmware before its hot path was rewritten for speed
# (commit f9654d3): the same digest is the same frames, spikes and spike times. 416.666 Hz
# is the highest rate the five-sensor hand accepts (app.Device.max_rate_mhz). The three
# runs at another rate than the default were re-recorded with protocol 1.1: the rate change
# now sends a SESSION frame after its HELLO, so every later frame's seq is one higher; with
# that seq taken back, the old digests came out again.
WIRE_DIGESTS = {
    (150_000, 3000): "947d95778a260baf470587526d768fb61da540b4e7548631986f721d475b734b",
    (416_666, 3000): "dbf4ff67f2ffc7e30c1de5b09f032da783f7c9a64506bd035c7044a882aaa55d",
    (37_000, 1000): "ebc0ba9dfa2500f90cd113410d979b7bf095f5d925b0e69e1fb96bf6e47960fa",
    (1_000, 60): "334305b193e7f75f2111461373263818224feecd6a856f781b58638ac66b545d",
}


@pytest.mark.parametrize("rate_mhz, samples", sorted(WIRE_DIGESTS))
def test_the_same_seed_gives_the_same_bytes_on_the_wire(rate_mhz, samples):
    out = device_script("digest", samples, rate_mhz)
    assert out["spikes"] > 0
    assert out["sha256"] == WIRE_DIGESTS[rate_mhz, samples]


def _on_board(name, *args):
    return run_on_board(TESTS / "device_checks.py", name, *args)


def test_calibration_file_entries_outside_raw_readings_are_left_out():
    out = _on_board("calibration")
    assert out["loaded"]["thumb"] == [100, 1500]
    for name in ("index", "middle", "ring", "little"):  # the config's values stand
        assert out["loaded"][name] == out["config"][name]
    assert out["broken"] == out["config"]


def test_rates_and_parameters_outside_what_the_firmware_holds_are_refused():
    out = _on_board("commands")
    # Five Bend Labs sensors: 5 x (mux select + two 3-byte reads) = 480 clocks at 400 kHz,
    # 1.2 ms a sample; the bus may fill half a slot, so 416.666 Hz is the fastest rate.
    assert out["bus_us"] == 1200
    assert out["max_rate_mhz"] == 416_666
    ok, bad = out["ok"], out["bad"]
    assert out["rate_acks"] == [bad, ok, ok, ok, bad, bad]  # 0.999 Hz .. 500 Hz
    assert out["rate_after"] == 416_666  # the last rate accepted stands
    acks = [ack for _, _, ack in out["params"]]
    assert acks == [ok, ok, bad, bad, bad] * len(acks[::5])  # low, high ok; beyond and NaN not
    assert out["unknown_param_ack"] == bad


@pytest.mark.parametrize("rate_mhz", [1_000, 150_000, 416_666])
@pytest.mark.parametrize("corner", ["high", "low"])
def test_the_sample_step_allocates_nothing_at_the_extremes(rate_mhz, corner):
    out = _on_board("extremes", rate_mhz, 1500 if rate_mhz > 1000 else 200, corner)
    assert out["heap_bytes"] == 0
    if corner == "high":
        assert out["spikes"] > 0


def test_a_rate_the_measured_steps_would_overfill_is_refused():
    # 15 transfers 200 us slower: a step of about 3.1 ms, which may fill 3/4 of a slot:
    # 100 Hz holds (7.5 ms), 400 Hz does not (1.9 ms); far from both limits, so a busy
    # machine's longer steps do not change the answer.
    out = _on_board("measured_limit", 200)
    assert 3000 <= out["step_recent_us"] < 7500
    ok, bad = out["ok"], out["bad"]
    assert out["acks"] == [ok, bad]
    fast = _on_board("measured_limit", 0)  # this machine's unix port: 100 Hz holds
    assert fast["acks"][0] == ok
