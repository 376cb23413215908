"""Tools for the board: the MicroPython unix port the firmware is tested in, and the
firmware bundle `neurohand flash` puts on the ESP32 (the same bytes the host's spindle model
runs)."""
