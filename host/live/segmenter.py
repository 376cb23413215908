"""Trials found in the signals: a grasp begins when the hand's grip rises above `on` and ends
(the release) when it has stayed below `off` for `hold_s`.

The grip signal is the sum over the fingertips of the normal force magnitude, in N (the
fingertip stream; any scalar that is ~0 when the hand is empty works). Hysteresis (on > off)
keeps noise from splitting a trial; `hold_s` keeps a brief slip from ending it. A trial's
window opens `lead_s` before the onset, so the classifier sees the closing as training
trials show it (the simulated and recorded trials start with the approach, a second or more
before contact).
"""

from dataclasses import dataclass


@dataclass
class SegmenterParams:
    on: float = 0.5  # N: grip that starts a trial
    off: float = 0.2  # N: grip below which the release counts
    hold_s: float = 0.3  # s the grip must stay below `off` for the release
    lead_s: float = 1.0  # s of signal before the onset that belong to the trial
    min_trial_s: float = 0.5  # shorter contacts are touches, not grasps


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
        self._below_since = None

    def update(self, t, grip):
        p = self.params
        if not self.in_trial:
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
