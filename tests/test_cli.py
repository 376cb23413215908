"""The `neurohand` command: help, decode, bench, and clear errors for user mistakes."""

import json
import subprocess
import sys

import numpy as np
import pytest
from test_fuzz import CLEAN

from neurohand.cli import main
from neurohand.link.spikelog import SPIKES_NPZ_FORMAT, read_log


def test_help_lists_the_subcommands(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for command in ("decode", "bench"):
        assert command in out


@pytest.mark.slow
def test_console_script_is_installed():
    exe = __import__("shutil").which(
        "neurohand", path=str(__import__("pathlib").Path(sys.executable).parent)
    )
    proc = subprocess.run([exe, "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.startswith("neurohand ")


@pytest.fixture
def clean_log(tmp_path):
    path = tmp_path / "log.bin"
    path.write_bytes(CLEAN)
    return path


def test_decode_json(clean_log, capsys):
    assert main(["decode", str(clean_log), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    for key in (
        "frames_ok",
        "crc_errors",
        "resyncs",
        "sequence_gaps",
        "spikes",
        "spikes_per_neuron",
    ):
        assert key in summary
    assert summary["crc_errors"] == 0 and summary["sessions"] == 3  # two resets (test_fuzz)
    assert sum(row["spikes"] for row in summary["spikes_per_neuron"]) == summary["spikes"]
    assert {row["afferent"] for row in summary["spikes_per_neuron"]} == {"Ia", "II"}


def test_decode_text_and_export(clean_log, tmp_path, capsys):
    out = tmp_path / "spikes.npz"
    assert main(["decode", str(clean_log), "--out", str(out), "--decoder", "portable"]) == 0
    text = capsys.readouterr().out
    assert "0 CRC errors" in text and "session 0" in text
    with np.load(out) as npz:
        assert str(npz["format"]) == SPIKES_NPZ_FORMAT
        expected = read_log(CLEAN)
        assert np.array_equal(npz["neuron"], expected.neuron)
        assert np.array_equal(npz["tick"], expected.tick)
        assert np.allclose(npz["time_s"], expected.tick * 1e-3)


def test_garbage_is_data_not_an_error(tmp_path, capsys):
    path = tmp_path / "garbage.bin"
    path.write_bytes(bytes(range(256)) * 20 + b"\x00" + CLEAN[: len(CLEAN) // 2])
    assert main(["decode", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["resyncs"] > 0 and summary["spikes"] > 0


@pytest.mark.parametrize("argv", [["decode", "/no/such/log.bin"], ["decode", "/"]])
def test_unreadable_log_is_one_clear_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("neurohand decode: error: cannot read") and err.count("\n") == 1


def test_unwritable_export_is_one_clear_line(clean_log, capsys):
    assert main(["decode", str(clean_log), "--out", "/no/such/dir/x.npz"]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_wrong_flag_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["decode", "--frobnicate"])
    assert exit_info.value.code == 2
    assert "usage" in capsys.readouterr().err


@pytest.mark.slow  # runs the benchmark, and the unix port
def test_bench_protocol_json(capsys):
    assert main(["bench", "protocol", "--json", "--duration", "3"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in (
        "bytes_per_spike", "entropy_bytes_per_spike", "ratio_to_bound", "frame_ms",
        "decode_spikes_per_s_fast", "decode_spikes_per_s_portable",
        "micropython_encode_us_per_frame",
    ):  # fmt: skip
        assert result[key] is not None, key
    assert result["decode_lossless"] and result["decoders_agree"]
    assert result["micropython_identical_bytes"] is True
    assert result["micropython_heap_bytes_per_frame"] == 0


def test_bench_encoders_json(capsys):
    assert main(["bench", "encoders", "--json", "--seconds", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["c_equals_numpy"] and result["streaming_equals_batch"]
    for key in ("c_neuron_updates_per_s", "numpy_neuron_updates_per_s", "speedup",
                "realtime_factor_full_hand"):  # fmt: skip
        assert result[key] > 0, key
    split = result["full_hand_us_per_simulated_s"]
    assert split["push"] > 0 and split["run_until"] > 0
    assert set(result["realtime_factor_by_chunk_ms"]) == {"20", "100", "1000"}


@pytest.mark.slow  # runs the benchmark in the unix port
def test_bench_firmware_json(capsys):
    assert main(["bench", "firmware", "--json", "--samples", "2000", "--no-count"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["rates"]) == {"150 Hz", "416.666 Hz"}  # and the fastest accepted
    for rate in result["rates"].values():
        assert rate["us_per_sample_unix_port"] > rate["fake_bus_us_per_sample"] > 0
        assert rate["heap_growth_bytes"] == 0  # the hot path allocates nothing
        assert rate["i2c_wire_us_per_sample"] == 1200  # 5 x 96 bus clocks at 400 kHz
        low, high = rate["esp32_estimate_pystone_us"]
        assert rate["i2c_wire_us_per_sample"] < low <= high
    assert "pystone" in result["esp32_estimate_method"]


@pytest.mark.slow
def test_instruction_counts_are_per_iteration(tmp_path):
    from neurohand.bench import instructions
    from neurohand.board import micropython_port

    if not instructions.available():
        pytest.skip(instructions.VALGRIND_HINT)

    def run(n, wrapper=()):
        script = tmp_path / ("loop%d.py" % n)
        script.write_text("x = 0\nfor i in range(%d):\n    x += i * 3\n" % n)
        micropython_port.run_script(script, wrapper=wrapper)

    total, emitted = instructions.per_iteration(run, lambda n: (n,), 1000, 21000)
    assert 20 < total < 2000  # one bytecode loop iteration: tens to hundreds of instructions
    assert emitted < 1  # bytecode only: nothing emitted at run time


@pytest.mark.slow
def test_flash_dry_run_builds_the_bundle(tmp_path, capsys):
    out = tmp_path / "bundle"
    assert main(["flash", "--dry-run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    # boot.py, main.py and config.py stay source (the board runs them by name; users edit
    # config); the rest is mpy-cross bytecode, shared_protocol under lib/.
    for name in ("boot.py", "main.py", "config.py", "app.mpy", "spindle.mpy",
                 "drivers/bendlabs.mpy", "lib/shared_protocol/spikes.mpy"):  # fmt: skip
        assert (out / name).exists(), name
        assert name in text
    assert (out / "app.mpy").read_bytes()[:1] == b"M"  # the .mpy magic
    assert "mpremote connect PORT cp -r" in text and "reset" in text


def test_flash_without_a_port_is_one_clear_line(capsys):
    assert main(["flash"]) == 2
    err = capsys.readouterr().err
    assert "--port is required" in err and err.count("\n") == 1


@pytest.mark.parametrize("argv", [["receive", "--help"], ["dataset", "info", "--help"],
                                  ["flash", "--help"], ["hil", "--help"], ["--help"], [],
                                  ["no-such-command"], ["bench", "--help"],
                                  ["bench", "protocol", "--help"]])  # fmt: skip
def test_commands_that_need_no_network_start_without_torch(argv):
    """Only the command being run is imported: the device, HIL and dataset commands, and
    the list of commands, start in a fraction of a second, without torch or scikit-learn."""
    code = (
        "import sys\nfrom neurohand.cli import main\ntry:\n    main(%r)\nexcept SystemExit:\n"
        "    pass\nprint(sorted(m for m in ('torch', 'sklearn') if m in sys.modules))" % argv
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    assert out.strip().splitlines()[-1] == "[]"


def test_hil_fails_when_the_firmware_crashes(monkeypatch, capsys):
    """A firmware that crashes at boot (as it did when a long run's trace outgrew the unix
    port's heap) makes `neurohand hil` fail with the crash's last line, after its card."""
    from neurohand.cli import hil

    card = {
        "device_boots": 3,
        "frames_received": 0,
        "firmware_crashes": [
            {"boots": 3, "stderr": "Traceback (most recent call last):\nMemoryError: allocating\n"}
        ],
    }
    monkeypatch.setattr(hil, "run_hil", lambda *args, **kwargs: card)
    assert main(["hil", "--duration", "1", "--json"]) == 1
    out, err = capsys.readouterr()
    assert json.loads(out)["device_boots"] == 3
    assert (
        err
        == "neurohand hil: the firmware crashed in 3 of 3 boots; last: MemoryError: allocating\n"
    )
