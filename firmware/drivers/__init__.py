"""Drivers for the chips on the hand: one class per chip, the I2C bus passed in, fixed
buffers so that reads allocate nothing."""


def bus_bits(data_bytes, register=False, read=False):
    """Clock cycles on the bus of one I2C transfer of data_bytes bytes: START, the address
    byte, 9 clocks per byte with its ACK, STOP. A register transfer (readfrom_mem /
    writeto_mem) adds the register byte, and a register read a repeated START and the
    address byte again."""
    bits = 9 * (data_bytes + 1) + 2
    if register:
        bits += 9
        if read:
            bits += 10
    return bits
