"""Opening the hand's sources for a LiveRunner: the ESP32's serial port (the receiver), the
OptoForce DAQ's serial port and the skin adapter (a serial port, or "udp:HOST:PORT" to bind).
Any of them may be left out; one that cannot be opened is a SensorError / PortError with a
one-line message, raised before anything runs."""

from ..link.receiver import Receiver
from ..sensors.optoforce import OptoForceDAQ
from ..sensors.skin import SkinReader


def skin_reader(address, on_sample):
    """A SkinReader for a serial port path or "udp:HOST:PORT"."""
    if address.startswith("udp:"):
        host, _, port = address[4:].rpartition(":")
        try:
            bind = (host or "0.0.0.0", int(port))
        except ValueError:
            raise ValueError("a UDP skin address is udp:HOST:PORT, not %r" % address) from None
        return SkinReader(udp_bind=bind, on_sample=on_sample)
    return SkinReader(port=address, on_sample=on_sample)


def open_sources(runner, esp32=None, optoforce=None, skin=None):
    """Start the given sources, feeding `runner`; returns them (close each when done)."""
    opened = []
    try:
        if optoforce:
            daq = OptoForceDAQ(optoforce, tare=True, on_sample=runner.on_force).start()
            opened.append(daq)
            runner.add_source("optoforce", daq)
        if skin:
            reader = skin_reader(skin, runner.on_skin).start()
            opened.append(reader)
            runner.add_source("skin", reader)
        if esp32:
            receiver = Receiver(esp32, on_batch=runner.on_batch, on_raw=runner.on_raw).start()
            opened.append(receiver)
            runner.add_source("esp32", receiver)
    except BaseException:
        for source in opened:
            source.close()
        raise
    return opened
