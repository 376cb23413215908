"""Trials found in the signals: a grasp begins when the hand's grip rises `on` above its
resting level and ends (the release) when it has stayed less than `off` above it for
`hold_s`.

The grip signal is the sum over the fingertips of the force magnitude, in N (the fingertip
stream; any scalar that rises with contact works). Its resting level is tracked while no
trial runs (an exponential average with time constant `baseline_tau_s`) and frozen during a
trial, so offset drift of the sensors (tens of mN per minute on an OptoForce) does not hold a
trial open. Hysteresis (on > off) keeps noise from splitting a trial; `hold_s` keeps a brief
slip from ending it. A trial's
window opens `lead_s` before the onset, so the classifier sees the closing as training
trials show it (the simulated and recorded trials start with the approach, a second or more
before contact).
"""

from dataclasses import dataclass


@dataclass
class SegmenterParams:
    # Grasps load the four fingertips with several N to tens of N in all; an empty hand's
    # sensors drift by a few tenths of a N over a trial, which `off` must stay above.
    on: float = 1.5  # N above rest: grip that starts a trial
    off: float = 0.75  # N above rest: grip below which the release counts
    hold_s: float = 0.3  # s the grip must stay below `off` for the release
    lead_s: float = 1.0  # s of signal before the onset that belong to the trial
    min_trial_s: float = 0.5  # shorter contacts are touches, not grasps
    baseline_tau_s: float = 2.0  # s: how fast the resting level follows drift


class Segmenter:
    """update(t, grip) per sample, in time order; returns an event or None:
    ("start", window_start_s) at the onset, ("end", release_s) at the detected release,
    ("cancel", t) when a contact ends too soon to be a grasp."""

    def __init__(self, params=None):
        self.params = params or SegmenterParams()
        if not self.params.on > self.params.off >= 0:
            raise ValueError("the thresholds must satisfy on > off >= 0")
        self.in_trial = False
        self.onset_s = None
        self.baseline = None
        self._last_t = None
        self._below_since = None

    def _track(self, t, grip):
        if self.baseline is None:
            self.baseline = grip
        else:
            dt = max(0.0, t - self._last_t)
            k = min(1.0, dt / self.params.baseline_tau_s)
            self.baseline += k * (grip - self.baseline)
        self._last_t = t

    def update(self, t, grip):
        p = self.params
        if self.baseline is None:
            self._track(t, grip)
        grip -= self.baseline
        if not self.in_trial:
            if grip < p.on:
                self._track(t, grip + self.baseline)
            if grip >= p.on:
                self.in_trial, self.onset_s, self._below_since = True, t, None
                return ("start", t - p.lead_s)
            return None
        if grip >= p.off:
            self._below_since = None
            return None
        if self._below_since is None:
            self._below_since = t
        if t - self._below_since < p.hold_s:
            return None
        self.in_trial = False
        if self._below_since - self.onset_s < p.min_trial_s:
            return ("cancel", t)
        return ("end", self._below_since)
