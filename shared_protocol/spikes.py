"""The SPIKES payload: every spike of one time window, entropy-coded.

A window is `window` ticks long; a neuron spikes at most once per tick, so its spikes in the
window are a set of positions 0..window-1. The payload is

    t0         u16 little-endian: low 16 bits of the window's first tick
    bitstream  MSB-first:
      kc       2 bits: Rice parameter of the counts (the encoder picks the cheapest)
      subset   1 bit: 0 = the frame covers neurons 0..n_neurons-1;
               1 = 16 bits first neuron, 16 bits neuron count follow
      then for each covered neuron, in id order:
        count  bounded Rice(kc, vmax=window)
        gaps   for the j-th of its spikes (j = 0..count-1), with p_-1 = -1:
               g = p_j - p_(j-1) - 1, known to lie in [0, gmax],
               gmax = (window - p_(j-1) - 1) - (count - j);
               nothing is sent when gmax == 0, else bounded Rice(gap_k(gmax, count - j), gmax)
      zero bits up to the next byte boundary

Given the count, the gaps of Poisson spikes are close to geometric with mean
gmax / (m + 1), m the spikes still to place; gap_k picks the Rice parameter for that mean, so
the code stays within about 15 % of the entropy bound without sending any per-neuron
parameter, and nothing depends on earlier frames.
"""

from .bits import BitReader
from .compat import micropython, ptr8, ptr16
from .constants import COUNT_K_BITS, MAX_PAYLOAD, SUBSET_FIELD_BITS

_HEADER_BITS = COUNT_K_BITS + 1 + 2 * SUBSET_FIELD_BITS  # worst case: a subset frame


def gap_k(gmax, remaining):
    """Rice parameter for a gap in [0, gmax] with `remaining` spikes left to place:
    floor(log2(gmax // (remaining + 1))), or 0 when that mean is below 1."""
    mean = gmax // (remaining + 1)
    k = 0
    while mean > 1:
        mean >>= 1
        k += 1
    return k


def max_neurons_per_frame(window):
    """Most neurons one SPIKES frame can carry so that any spike pattern fits MAX_PAYLOAD.

    Per neuron: the count costs at most window + 1 bits (kc = 0 is never beaten by the
    chosen kc over the whole frame), and the gaps at most window - count unary bits plus
    count * (1 + kmax), kmax = floor(log2(window)); so at most window * (2 + kmax) + 1.
    """
    kmax = gap_k(window, 0)
    per_neuron = window * (2 + kmax) + 1
    return ((MAX_PAYLOAD - 2) * 8 - _HEADER_BITS) // per_neuron


@micropython.viper
def _count_k(counts_buf, first: int, end: int, window: int) -> int:
    counts = ptr16(counts_buf)
    best_k = 0
    best_bits = -1
    for k in range(1 << int(COUNT_K_BITS)):
        qmax = window >> k
        bits = 0
        for i in range(first, end):
            q = int(counts[i]) >> k
            bits += q + k + (1 if q < qmax else 0)
        if best_bits < 0 or bits < best_bits:
            best_bits = bits
            best_k = k
    return best_k


@micropython.native
def encode_into(buf, offset, t0, counts, positions, stride, window, n_neurons, first=0, count=-1):
    """Write a SPIKES payload at buf[offset:]; return its end offset.

    counts[i] (an array("H")) is neuron i's number of spikes in the window; its positions
    (a bytearray; ascending, each in 0..window-1) are positions[i * stride : i * stride +
    counts[i]]. The payload covers neurons first .. first + count - 1 (count -1: up to
    n_neurons). Raises ValueError for positions that are not strictly ascending inside the
    window.
    """
    if count < 0:
        count = n_neurons - first
    whole = 1 if first == 0 and count == n_neurons else 0
    return _encode(buf, offset, t0, counts, positions, stride, window, first, count, whole)


@micropython.viper
def _encode(
    buf_obj, offset: int, t0: int, counts_buf, positions_buf, stride: int, window: int,
    first: int, count: int, whole: int,
) -> int:  # fmt: skip
    """encode_into's work. This is the device's hot path, so the bit writing (BitReader's
    counterpart) is inline, on machine-word locals: no method calls, no allocation. acc
    holds nacc (< 8) pending bits between codes and never more than 23."""
    buf = ptr8(buf_obj)
    counts = ptr16(counts_buf)
    positions = ptr8(positions_buf)
    end = first + count
    k_bits = int(COUNT_K_BITS)  # imported names are objects in viper code
    subset_bits = int(SUBSET_FIELD_BITS)
    buf[offset] = t0 & 0xFF
    buf[offset + 1] = (t0 >> 8) & 0xFF
    pos = offset + 2
    kc = int(_count_k(counts_buf, first, end, window))
    if whole:
        acc = kc << 1  # kc, subset flag 0
        nacc = k_bits + 1
    else:
        acc = (((kc << 1) | 1) << subset_bits) | first
        nacc = k_bits + 1 + subset_bits
        while nacc >= 8:
            nacc -= 8
            buf[pos] = (acc >> nacc) & 0xFF
            pos += 1
        acc = ((acc & ((1 << nacc) - 1)) << subset_bits) | count
        nacc += subset_bits
    for i in range(first, end):
        n = int(counts[i])
        base = i * stride
        # Code n items: first the count (k = kc, vmax = window), then each gap.
        value = n
        k = kc
        vmax = window
        prev = -1
        j = -1
        while True:
            if vmax:
                q = value >> k
                term = 1 if q < (vmax >> k) else 0  # no stop bit when q is at its bound
                while q > 15:
                    acc = (acc << 16) | 0xFFFF
                    nacc += 16
                    q -= 16
                    while nacc >= 8:
                        nacc -= 8
                        buf[pos] = (acc >> nacc) & 0xFF
                        pos += 1
                    acc &= (1 << nacc) - 1
                acc = (acc << (q + term)) | (((1 << q) - 1) << term)
                nacc += q + term
                while nacc >= 8:
                    nacc -= 8
                    buf[pos] = (acc >> nacc) & 0xFF
                    pos += 1
                acc = ((acc & ((1 << nacc) - 1)) << k) | (value & ((1 << k) - 1))
                nacc += k
                while nacc >= 8:
                    nacc -= 8
                    buf[pos] = (acc >> nacc) & 0xFF
                    pos += 1
                acc &= (1 << nacc) - 1
            j += 1
            if j >= n:
                break
            p = int(positions[base + j])
            vmax = window - prev - 1 - (n - j)  # gmax
            value = p - prev - 1
            if value < 0 or value > vmax:
                raise ValueError("spike positions must ascend inside the window")
            prev = p
            m = vmax // (n - j + 1)  # gap_k, inline
            k = 0
            while m > 1:
                m >>= 1
                k += 1
    if nacc:
        buf[pos] = (acc << (8 - nacc)) & 0xFF
        pos += 1
    return pos


def decode(buf, start, end, n_neurons, window, neurons, offsets):
    """Decode the SPIKES payload buf[start:end]; return t0 (the u16 field).

    Appends each spike's neuron id to `neurons` and its position in the window to `offsets`,
    in neuron order, then time order. Raises ValueError for a malformed payload; on error
    the lists may hold a partial result, so pass fresh ones.
    """
    if end - start < 3:
        raise ValueError("SPIKES payload too short")
    t0 = buf[start] | (buf[start + 1] << 8)
    reader = BitReader(buf, start + 2, end)
    kc = reader.get(COUNT_K_BITS)
    first = 0
    count = n_neurons
    if reader.get(1):
        first = reader.get(SUBSET_FIELD_BITS)
        count = reader.get(SUBSET_FIELD_BITS)
        if first + count > n_neurons:
            raise ValueError("neuron subset beyond the session's neurons")
    for i in range(first, first + count):
        n = reader.get_rice(kc, window)
        prev = -1
        for j in range(n):
            gmax = window - prev - 1 - (n - j)
            gap = reader.get_rice(gap_k(gmax, n - j), gmax) if gmax else 0
            prev += gap + 1
            neurons.append(i)
            offsets.append(prev)
    if not reader.at_clean_end():
        raise ValueError("bytes after the SPIKES bitstream")
    return t0
