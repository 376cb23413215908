"""Device-to-host clock alignment.

The device stamps spikes on its session clock (crystal, tens of ppm off); the host needs them
on its own monotonic clock. Model: host_s = offset_s + (1 + drift) * device_us * 1e-6, fitted
by least squares to ping round trips. A ping sent at host time h1 and answered at h2 with
device time d puts d at host time (h1 + h2) / 2 within +-(h2 - h1) / 2; only the pings with
the shortest round trips of the recent window enter the fit, since queueing delays are
one-sided. The defaults (the quarter with the shortest round trips of the last 256 pings,
two minutes at the receiver's 2 Hz) were chosen on simulated links with 1 ms exponential
delays each way: drift within about 1 ppm, offset within about 0.1 ms; a window of 64
pings gave 6 ppm. Before two pings exist, STATUS arrivals give a rough offset (they can
only be late, by the link and buffer delay).
"""

from collections import deque

import numpy as np

OUTLIER_SLACK_S = 1e-3  # beyond half its round trip, a ping may sit this far off the line
MAX_DRIFT = 1e-3  # 1000 ppm: far beyond any crystal's error


class ClockAlignment:
    def __init__(self, window=256, keep_fraction=0.25):
        self.pings = deque(maxlen=window)  # (device_us, host_mid_s, rtt_s)
        self.keep_fraction = keep_fraction
        self._status_offset_s = None
        self._fit = None  # (offset_s, slope) with host_s = offset_s + slope * device_s

    def reset(self):
        """A new session: its clock starts again."""
        self.pings.clear()
        self._status_offset_s = None
        self._fit = None

    def add_ping(self, host_send_s, host_recv_s, device_us):
        self.pings.append((device_us, 0.5 * (host_send_s + host_recv_s), host_recv_s - host_send_s))
        self._refit()

    def add_status(self, host_recv_s, device_us):
        offset = host_recv_s - device_us * 1e-6
        if self._status_offset_s is None or offset < self._status_offset_s:
            self._status_offset_s = offset  # the least-delayed arrival is the best bound

    def _refit(self):
        if len(self.pings) < 2:
            self._fit = None
            return
        data = np.array(self.pings)
        keep = max(2, int(len(data) * self.keep_fraction))
        best = data[np.argsort(data[:, 2])[:keep]]
        device_s = best[:, 0] * 1e-6
        if np.ptp(device_s) < 0.5:
            # Too short a baseline for a slope: take the offset alone.
            self._fit = (float(np.mean(best[:, 1] - device_s)), 1.0)
            return
        host_s = best[:, 1]
        slope, offset = np.polyfit(device_s, host_s, 1)
        # A ping that does not fit (an answer placed in the wrong session, a garbled time
        # that passed its CRC) would pull the line far off: drop those far from the fit,
        # further than their own round trip allows, and fit again.
        residual = np.abs(host_s - (offset + slope * device_s))
        inliers = residual <= 0.5 * best[:, 2] + OUTLIER_SLACK_S
        if 2 <= inliers.sum() < len(best) and np.ptp(device_s[inliers]) >= 0.5:
            slope, offset = np.polyfit(device_s[inliers], host_s[inliers], 1)
        if abs(slope - 1.0) > MAX_DRIFT:
            # No crystal is this far off: the fit is wrong, the offset alone is not.
            self._fit = (float(np.median(host_s - device_s)), 1.0)
            return
        self._fit = (float(offset), float(slope))

    @property
    def ready(self):
        return self._fit is not None or self._status_offset_s is not None

    @property
    def offset_s(self):
        if self._fit is not None:
            return self._fit[0]
        return self._status_offset_s

    @property
    def drift_ppm(self):
        """How fast the device's crystal runs against the host clock: +25 means the device
        counts 25 us too many per second (the convention of a crystal's ppm rating)."""
        return (1.0 / self._fit[1] - 1.0) * 1e6 if self._fit is not None else 0.0

    @property
    def uncertainty_s(self):
        """Half the shortest round trip in the fit window: the bound on the offset error."""
        return 0.5 * min(p[2] for p in self.pings) if self.pings else None

    def to_host(self, device_us):
        """Host time (s) of device session time(s) in microseconds (scalar or array)."""
        if self._fit is not None:
            offset, slope = self._fit
            return offset + slope * np.asarray(device_us, dtype=np.float64) * 1e-6
        if self._status_offset_s is not None:
            return self._status_offset_s + np.asarray(device_us, dtype=np.float64) * 1e-6
        return None
