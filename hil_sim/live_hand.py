"""The simulated hand played in real time: a schedule of simulated grasps (hil_sim.grasp,
the same trials the datasets hold), back to back with an empty hand between them, as the
sources of the emulated OptoForce DAQ and skin cells and as the stretch trace the firmware's
simulated Bend Labs sensors read.

Between trials (and before the first) the hand is open and empty: fingertip forces and skin
forces are what the next trial starts with (its offsets and noise), temperatures and
accelerations its first values, the stretch its first sample. Within a trial every signal is
the trial's own samples: the fingertip forces and the stretch linearly interpolated, so that
the DAQ and the firmware sample them at their own clocks as they would a real hand; the skin
cells' packets replayed as the trial holds them (they are already the cells' send-on-delta
output), with heartbeats in the gaps.
"""

from dataclasses import dataclass

import numpy as np

from .grasp import make_trial, trial_specs
from .skin import HEARTBEAT_S, Replay
from .traces import TRACE_RATE_HZ

STRETCH_FULL_MM = 13.0  # the grasp world's full flexion (grasp.STRETCH_MM_PER_DEG x 100 deg)


@dataclass
class Scheduled:
    start_s: float  # on the session's clock (0 = the session's start)
    end_s: float
    labels: dict


class SimulatedHand:
    def __init__(self, specs, gap_s=1.5, first_s=1.0):
        self.trials = [make_trial(spec) for spec in specs]
        self.schedule, t = [], first_s
        for trial in self.trials:
            self.schedule.append(Scheduled(t, t + trial.duration_s, dict(trial.labels)))
            t += trial.duration_s + gap_s
        self.duration_s = t
        self._starts = np.array([s.start_s for s in self.schedule])

    @classmethod
    def random(cls, n_trials, seed, objects=None, **kw):
        """n_trials grasps drawn at random (every spec seeded): every object once, in a
        random pose and order, before any object comes again, and an object's poses by
        turns (so 14 grasps hold each object, 42 each object and pose)."""
        specs = trial_specs(1, seed, objects) if objects else trial_specs(1, seed)
        rng = np.random.default_rng(seed)
        poses = {}
        for k in rng.permutation(len(specs)):
            poses.setdefault(specs[k]["object"], []).append(k)
        chosen = []
        for turn in range(-(-n_trials // len(poses))):
            for obj in rng.permutation(sorted(poses)):
                chosen.append(poses[obj][turn % len(poses[obj])])
        return cls([specs[k] for k in chosen[:n_trials]], **kw)

    @classmethod
    def of(cls, obj, pose, n_trials, seed, **kw):
        """n_trials grasps of one object, in one pose or in its poses by turns."""
        specs = trial_specs(n_trials, seed, (obj,))
        if pose:
            specs = [s for s in specs if s["pose"] == pose]
        else:
            specs = sorted(specs, key=lambda s: s["index"])  # stable: the poses by turns
        if not specs:
            raise ValueError("no simulated grasps of %r in pose %r" % (obj, pose))
        return cls(specs[:n_trials], **kw)

    def _locate(self, t):
        """(trial index, time within it): the trial running at t, or the next one (time < 0)
        in a gap, or the last one after the schedule."""
        k = int(np.searchsorted(self._starts, t, side="right")) - 1
        if k < 0:
            return 0, t - self._starts[0]
        if t - self._starts[k] > self.trials[k].duration_s and k + 1 < len(self.trials):
            return k + 1, t - self._starts[k + 1]
        return k, t - self._starts[k]

    def fingertip(self, t):
        """(4, 3) forces in N at session time t."""
        k, tt = self._locate(t)
        s = self.trials[k].streams["fingertip"]
        row = [np.interp(tt, s.t, s.values[:, c]) for c in range(s.values.shape[1])]
        return np.reshape(row, (-1, 3))

    def skin_source(self, cell):
        """source(t) -> (forces, accelerations, temperatures) of one cell at t: its last
        packet's values, the hand's truth to compare what the host received with (the live
        link replays the packets themselves: skin_replay)."""

        def source(t):
            k, tt = self._locate(t)
            s = self.trials[k].streams["skin"]
            rows = np.flatnonzero(s.source == cell)
            if not len(rows):
                return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (25.0, 25.0)
            i = rows[max(0, int(np.searchsorted(s.t[rows], tt, side="right")) - 1)]
            v = s.values[i]
            return tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:8])

        return source

    def skin_replay(self, cell, extra_s=5.0):
        """The packets one cell sends over the session (EmulatedSkin): each trial's samples of
        the cell at their session times; between trials (and before the first, and for
        `extra_s` after the last) the value the hand holds there, sent as the gap starts and
        then as heartbeats every HEARTBEAT_S."""
        times, values = [], []
        gap_from, held = 0.0, None
        for scheduled, trial in zip(self.schedule, self.trials):
            s = trial.streams["skin"]
            rows = np.flatnonzero(s.source == cell)
            if not len(rows):
                continue
            t = scheduled.start_s + s.t[rows]
            beats = np.arange(gap_from, scheduled.start_s, HEARTBEAT_S)
            times += [beats, t]
            values += [np.tile(s.values[rows[0]], (len(beats), 1)), s.values[rows]]
            gap_from, held = scheduled.end_s, s.values[rows[-1]]
        if held is None:  # the cell is in no trial: an idle cell, room temperature
            held = np.array([0, 0, 0, 0, 0, 0, 25.0, 25.0])
        beats = np.arange(gap_from, self.duration_s + extra_s, HEARTBEAT_S)
        times.append(beats)
        values.append(np.tile(held, (len(beats), 1)))
        return Replay(np.concatenate(times), np.concatenate(values).astype(np.float64))

    def stretch_trace(self, rate_hz=TRACE_RATE_HZ, extra_s=5.0):
        """(angle_deg, stretch_mm) arrays (samples, 5) over the whole session, for
        traces.write_trace."""
        grid = np.arange(int((self.duration_s + extra_s) * rate_hz) + 1) / rate_hz
        located = [self._locate(t) for t in grid]
        which = np.array([k for k, _ in located])
        within = np.array([tt for _, tt in located])
        angle = np.zeros((len(grid), 5))
        stretch = np.zeros((len(grid), 5))
        for k, trial in enumerate(self.trials):
            rows = which == k
            s = trial.streams["stretch"]
            for f in range(5):
                angle[rows, f] = np.interp(within[rows], s.t, s.values[:, 2 * f])
                stretch[rows, f] = np.interp(within[rows], s.t, s.values[:, 2 * f + 1])
        return angle, stretch

    def truth_at(self, t):
        """Labels of the scheduled trial whose [start, end] is nearest to t."""
        gaps = [max(s.start_s - t, t - s.end_s, 0.0) for s in self.schedule]
        return self.schedule[int(np.argmin(gaps))].labels
