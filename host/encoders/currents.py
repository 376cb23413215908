"""Sensor samples -> receptor input currents (mV/ms), held between samples.

    SA       I = g_SA |x| + b_SA              x: tared force (N); either sign of a shear axis;
                                              b_SA a bias current
    RA       I = g_RA |x_k - x_k-1| / max(t_k - t_k-1, T_s)   the magnitude of the rate of
                                              change, from the channel's previous sample (0 for
                                              the first); T_s the source's sample period, since
                                              no sensor reports a change faster than it samples
    thermo   I = I_max exp(-(T_max - T)^2 / (2 sigma^2)) for T < T_max, I_max above;
             sigma = T_max - T_a  (T_max 52 C, T_a 38 C, I_max 20: the paper's tuning)

Gains (constructor parameters of `Gains`) put each sensor's working range on the neurons'
useful firing range. Spikes in the first second of a held input (tests/test_encoders.py
checks this table):

    SA fingertip  5 per N,       0 N -> 0, 0.1 N -> 7, 0.5 N -> 12, 1 N -> 17, 2 N -> 27,
                  bias 3.6 mV/ms 4 N -> 45, 8 N -> 78, 16 N -> 172 (from rest under the bias;
                                 fingertip grasp forces are 0.5-15 N; the OMD-20-SE-40N spans
                                 40 N). The SA rheobase is 3.8 mV/ms, so the bias puts the
                                 threshold at 0.04 N: human fingertip SA afferents respond to
                                 a few mN ([sa-threshold] in docs/references.md), and 0.04 N
                                 is four times the OptoForce's noise on a noisy set-up, so a
                                 sensor at rest stays silent. Without the bias the threshold
                                 is 0.76 N, which hides the light shear of most contacts
                                 (docs/evaluation/snn-recipe, sixth round).
    SA skin       12 per N,      0.25 N -> 1 (onset), 0.5 N -> 13, 1 N -> 25, 2 N -> 47,
                  no bias        4 N -> 87 (a palm press spreads over 7 cells x 3 sensors:
                                 0.1-3 N each: above the 0.32 N threshold, which a bias of
                                 3.32 mV/ms would move to 0.04 N; that changed nothing,
                                 docs/evaluation/snn-recipe, seventh round)
    RA fingertip  0.1 per N/s    5 N/s -> 1 (the onset only), 10 N/s -> 9, 50 N/s -> 22,
                                 200 N/s -> 63. The RA neuron fires from 0.66 mV/ms on; the
                                 OptoForce's noise (2.5 mN resolution; 10 mN on a noisy
                                 set-up) differentiates to 1.5-5 N/s at 350 Hz, which this
                                 gain keeps below it.
    RA skin       0.25 per N/s   2 N/s -> 1, 10 N/s -> 14, 50 N/s -> 43, 200 N/s -> 204
                                 (send-on-delta already holds back changes below 0.02 N)
    RA accel.     0.1 per g/s    2.5 g/s -> 0, 25 g/s -> 14, 100 g/s -> 33, 500 g/s -> 204
    thermo        25 C -> 17 (ongoing activity), 32 C -> 28, 38 C -> 42 (after a burst:
                  the first intervals 3 and 4 ms), 52 C -> 63

The state a streaming encoder carries is the previous sample of each RA channel.

The float operations: everything in float64, rounded once to float32 at the end:
    SA       gain * |x| + bias
    RA       dt = max(t - t_prev, T_s)  (NaN stays NaN);  rate = |x - x_prev| * (1 / dt) if
             dt > 0 else 0;  gain * rate.  (t_prev, x_prev) = (t, x) for a channel's first
             sample
    thermo   q = T_max - T;  I_max if T >= T_max else I_max * exp((-0.5 * (q * q)) / sigma^2)
             with sigma^2 computed as sigma**2 in Python and exp that of exp64.py (the same bits on
             every machine)
"""

from dataclasses import dataclass

import numpy as np

from .exp64 import exp64

T_MAX_C = 52.0
T_A_C = 38.0
I_MAX = 20.0


@dataclass(frozen=True)
class Gains:
    sa_fingertip_per_n: float = 5.0
    sa_fingertip_bias: float = 3.6  # mV/ms, just under the SA rheobase
    sa_skin_per_n: float = 12.0
    sa_skin_bias: float = 0.0  # mV/ms
    ra_fingertip_per_n_per_s: float = 0.1
    ra_skin_per_n_per_s: float = 0.25
    ra_accel_per_g_per_s: float = 0.1
    t_max_c: float = T_MAX_C
    t_a_c: float = T_A_C
    i_max: float = I_MAX


DEFAULT_GAINS = Gains()


def sa_current(values, gain, bias=0.0):
    return gain * np.abs(values) + bias


def ra_current(times_s, values, gain, previous=None, min_interval_s=0.0):
    """RA currents of samples (n, channels) at times_s (n,), given the channel's previous
    (time, values) or None; intervals shorter than min_interval_s count as min_interval_s.
    Returns (currents, last (time, values))."""
    times_s = np.asarray(times_s, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if previous is None:
        t_before = np.concatenate([times_s[:1], times_s[:-1]])
        x_before = np.concatenate([values[:1], values[:-1]])
    else:
        t_before = np.concatenate([[previous[0]], times_s[:-1]])
        x_before = np.concatenate([previous[1][None, :], values[:-1]])
    dt = np.maximum(times_s - t_before, min_interval_s)
    safe = np.where(dt > 0, dt, 1.0)
    rate = np.where((dt > 0)[:, None], np.abs(values - x_before) * (1.0 / safe)[:, None], 0.0)
    return gain * rate, (float(times_s[-1]), values[-1].copy())


def thermo_current(temperature_c, gains=DEFAULT_GAINS):
    sigma = gains.t_max_c - gains.t_a_c
    t = np.asarray(temperature_c, dtype=np.float64)
    q = gains.t_max_c - t
    exponent = -0.5 * (q * q) / sigma**2  # q * q: what numpy computes for q ** 2
    below = gains.i_max * exp64(exponent)
    return np.where(t >= gains.t_max_c, gains.i_max, below)
