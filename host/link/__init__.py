"""The link from the hand's ESP32: frames in, spikes on the host clock out.

serial_link   pyserial reader threads that survive a vanished port (shared with sensors/)
receiver      the live receiver: framing and sessions (shared_protocol), the handshake,
              re-asking for a lost session, recording the byte stream
clock         the device clock mapped onto the host's, from pings and STATUS
spikelog      a recorded byte log decoded into spike arrays (fastdecode: the C decoder)
"""
