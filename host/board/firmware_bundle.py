"""The firmware as it goes onto the ESP32: modules compiled to .mpy with mpy-cross (native
code for the Xtensa core, where the firmware asks for it), the shared protocol under /lib,
and the files MicroPython runs or users edit (boot.py, main.py, config.py) kept as source.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import shared_protocol

# The firmware's one copy: installed inside the package (neurohand/firmware, pyproject.toml
# maps it there), or the repository's firmware/ in a checkout (an editable install).
_PACKAGE = Path(__file__).resolve().parent.parent
_PACKAGED = _PACKAGE / "firmware"
FIRMWARE = _PACKAGED if (_PACKAGED / "main.py").is_file() else _PACKAGE.parent / "firmware"
SHARED = Path(shared_protocol.__file__).resolve().parent
KEEP_AS_SOURCE = ("boot.py", "main.py", "config.py")  # run by name, or edited on the board
ESP32_ARCH = "xtensawin"


def find_tool(name):
    """A console tool next to this Python (a venv) or on PATH, else None."""
    return shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)


def _compile(mpy_cross, source, target, arch):
    target.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        [mpy_cross, "-march=" + arch, "-o", str(target), str(source)],
        capture_output=True, text=True,
    )  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError("mpy-cross failed on %s: %s" % (source, proc.stderr.strip()))


def build_bundle(out, arch=ESP32_ARCH):
    """Write the device's file tree into out; return its files (paths relative to out)."""
    mpy_cross = find_tool("mpy-cross")
    if mpy_cross is None:
        raise FileNotFoundError("mpy-cross not found (pip install mpy-cross)")
    out = Path(out)
    files = []
    sources = [(p, p.relative_to(FIRMWARE)) for p in sorted(FIRMWARE.rglob("*.py"))]
    sources += [(p, Path("lib") / "shared_protocol" / p.name) for p in sorted(SHARED.glob("*.py"))]
    for source, relative in sources:
        if "__pycache__" in source.parts:
            continue
        if relative.as_posix() in KEEP_AS_SOURCE:
            target = out / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        else:
            target = (out / relative).with_suffix(".mpy")
            _compile(mpy_cross, source, target, arch)
        files.append(target.relative_to(out))
    return files


def deploy_command(port, bundle):
    """The mpremote command that copies the bundle to the board's flash and resets it."""
    mpremote = find_tool("mpremote")
    if mpremote is None:
        raise FileNotFoundError("mpremote not found (pip install mpremote)")
    entries = sorted(p.name for p in Path(bundle).iterdir())
    return [mpremote, "connect", port, "cp", "-r", *entries, ":", "+", "reset"]
