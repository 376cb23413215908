"""The live loop: the hand's sources read concurrently, encoded as they arrive, trials found
and classified while the hand grasps.

Each source has its own reader thread (the drivers' and the receiver's) that hands samples
or spike batches to a callback here, which only queues them. Every `period_s` the loop (the
caller's thread) takes what is queued and, on the host clock (time.monotonic, 0 at start):

    fingertip samples   -> the receptor encoder ("fingertip"), and the grip for the segmenter
    skin samples        -> the receptor encoder ("cellN")
    ESP32 spike batches -> the binner, once the receiver's clock alignment places them
    encoder.run_until(now - margin_s), binner.take(now - margin_s)

`margin_s` is how long the loop waits for a sample to arrive before its time is encoded
(later ones are counted late: the encoder's late_samples, the binner's late_spikes). Bins
are kept for `history_s` so that a trial's window can open before its onset is seen
(segmenter.py, lead_s). At a trial's start the classifier is reset and fed the bins from the
window's start; after every bin it holds a decision (decision.py); at the release it gives
the final one. With early_confidence P (the "confidence" decision policy), the first bin
whose decision's confidence reaches P decides the trial at once (its info's "early"), and
the release only when none does. Events go to `on_event(kind, info)`: "start", "decision"
(every decision_every_s), "early", "final", "cancel", "status" (every status_every_s: per
source its rate and counters), "source-lost" (once per source that stops; the others go
on), "fallback" (a lost source's fallback model takes over; in_progress: a trial was).

`fallbacks` {source: (model, classifier)}: a model trained without that source's channels
(its inputs a subset of the main model's), which classifies every trial after the source is
lost (the first source lost decides: no fallback is trained without two sources). The trial
in progress at the loss is re-fed to it from its window's start and judged by both models
(decision.JointDecision: the main model's opinion of the bins before the loss times the
fallback's of the whole trial, over the fallback's of the bins before the loss).
"""

import collections
import threading
import time

import numpy as np

from ..encoders.hand import HandEncoder
from ..layout import Layout
from .binner import Binner
from .decision import JointDecision, LiveClassifier, SubsetClassifier
from .segmenter import Segmenter

ESP32 = "esp32"
HOST = "host"
ESP32_COUNTERS = ("frames_ok", "crc_errors", "frames_lost", "spikes")  # shown in the status


def spindle_names(hello):
    """Model channel names of the neurons of a HELLO's address map: "stretch<i>.<afferent>",
    i the sensor's index in the firmware's sensor list (config.SENSORS, the order of the
    datasets' stretch stream)."""
    from shared_protocol.constants import AFFERENT_NAMES

    return ["stretch%d.%s" % (sensor, AFFERENT_NAMES[afferent])
            for sensor, afferent in hello.neurons]  # fmt: skip


class _Inbox:
    """A thread-safe list the reader threads append to and the loop empties."""

    def __init__(self):
        self._items = []
        self._lock = threading.Lock()
        self.received = 0

    def put(self, item):
        with self._lock:
            self._items.append(item)
            self.received += 1

    def take(self):
        with self._lock:
            items, self._items = self._items, []
        return items


class _NoClassifier:
    """What a runner without a model (a recorder) classifies with: nothing."""

    channels, bin_ms, bins = [], 40.0, 0

    def reset(self):
        pass

    def feed(self, counts):
        pass

    def decision(self):
        return None, 0.0, 0


class LiveRunner:
    def __init__(self, model, classifier, segmenter=None, layout=None, period_s=0.02,
                 margin_s=0.1, history_s=3.0, decision_every_s=0.5, status_every_s=2.0,
                 on_event=None, clock=time.monotonic, early_confidence=None,
                 fallbacks=None):  # fmt: skip
        self.layout = layout if layout is not None else Layout()
        # model None: segment and report, classify nothing (the recorder)
        self.live = LiveClassifier(model, classifier) if model is not None else _NoClassifier()
        self._fallbacks = {name: SubsetClassifier(LiveClassifier(*pair), self.live.channels)
                           for name, pair in (fallbacks or {}).items()}  # fmt: skip
        self._next_live = None  # the fallback, once the trial the loss interrupted is over
        if any(f.bin_ms != self.live.bin_ms for f in self._fallbacks.values()):
            raise ValueError("a fallback model must have the main model's bin width")
        self.segmenter = segmenter or Segmenter()
        self.period_s, self.margin_s, self.history_s = period_s, margin_s, history_s
        self.decision_every_s, self.status_every_s = decision_every_s, status_every_s
        self.on_event = on_event or (lambda kind, info: None)
        self.clock = clock
        self.early_confidence = early_confidence
        self.encoder = HandEncoder(self.layout)
        self.binner = Binner(self.live.channels, self.live.bin_ms)
        self.binner.register(HOST, self.layout.neuron_names())
        # model inputs that neither this hand's encoders nor the ESP32's afferents provide
        self.unknown_channels = [c for c in self.binner.missing_channels()
                                 if not c.startswith("stretch")]  # fmt: skip
        self.fingertip, self.skin, self.spikes, self.raw = _Inbox(), _Inbox(), _Inbox(), _Inbox()
        self.taps = []  # tap(stream, times, values, source): every sample, on the host clock
        self.sources = {}  # name -> the driver or receiver, for status
        self._lost = set()
        self._last_status = (0.0, {})
        self._hello = None
        self._history = collections.deque()  # (first bin index, counts) blocks
        self._bins_seen = 0
        self.trial = None  # dict of the trial in progress
        self.trials = []  # finished trials: dicts with the final decision
        self.trial_inputs = []  # per finished trial, the (channels, bins) counts it was fed
        self._fed = []
        self.t0 = None
        self._normal_columns = [3 * k + 2 for k in range(len(self.layout.fingertips))]

    # --- sources (their callbacks run in the reader threads) --------------------------------

    def add_source(self, name, source):
        self.sources[name] = source

    def on_force(self, sample):
        self.fingertip.put(sample)

    def on_skin(self, sample):
        self.skin.put(sample)

    def on_batch(self, batch):
        self.spikes.put(batch)

    def on_raw(self, batch):
        self.raw.put(batch)

    # --- the loop ---------------------------------------------------------------------------

    def run(self, duration_s=None, stop=None):
        """Run until duration_s of host time, or stop() returns True; returns self.trials."""
        self.t0 = self.clock()
        last_status = last_decision = 0.0
        next_tick = 0.0
        while True:
            now = self.clock() - self.t0
            if (duration_s is not None and now >= duration_s) or (stop and stop()):
                break
            self.step(now)
            if now - last_status >= self.status_every_s:
                last_status = now
                self.on_event("status", self.status(now))
            if self.trial is not None and now - last_decision >= self.decision_every_s:
                last_decision = now
                self._emit_decision("decision", now)
            next_tick += self.period_s
            time.sleep(max(0.0, next_tick - (self.clock() - self.t0)))
        if self.trial is not None:  # stopped mid-trial: its decision so far is the final one
            self.trial["release_s"] = now
            self.trial["stopped"] = True
            self._finish(now)
        return self.trials

    def step(self, now):
        events = self._take_fingertip()
        self._take_skin()
        self._take_spikes()
        self._take_raw()
        until = now - self.margin_s
        if until > 0:
            spikes = self.encoder.run_until(until)
            self.binner.add(HOST, spikes.neuron, spikes.time_s)
            first = self.binner.bins_taken
            counts = self.binner.take(until)
            if counts.shape[1]:
                self._keep(first, counts)
                if self.trial is not None:
                    self._feed(counts, now)
        for kind, t in events:
            self._on_segment(kind, t, now)
        self._check_sources(now)

    def _take_fingertip(self):
        samples = self.fingertip.take()
        if not samples:
            return []
        times = np.array([s.host_time_s - self.t0 for s in samples])
        forces = np.array([s.forces.reshape(-1) for s in samples], dtype=np.float64)
        self.encoder.push("fingertip", times, forces)
        for tap in self.taps:
            tap("fingertip", times, forces, None)
        events = []
        grip = np.linalg.norm(forces.reshape(len(samples), -1, 3), axis=2).sum(axis=1)
        for t, g in zip(times, grip):
            event = self.segmenter.update(t, float(g))
            if event:
                events.append(event)
        return events

    def _take_skin(self):
        by_cell = collections.defaultdict(list)
        for s in self.skin.take():
            by_cell[s.cell_id].append(s)
        for cell, samples in by_cell.items():
            times = np.array([s.host_time_s - self.t0 for s in samples])
            values = np.array([np.concatenate([s.forces, s.accel, s.temps]) for s in samples])
            self.encoder.push("cell%d" % cell, times, values)
            for tap in self.taps:
                tap("skin", times, values, cell)

    def _take_spikes(self):
        receiver = self.sources.get(ESP32)
        for batch in self.spikes.take():
            if batch.host_s is None:
                continue  # before the clock is aligned: no host time to put them at
            hello = receiver.hello if receiver is not None else None
            if hello is not None and hello is not self._hello:
                self._hello = hello
                self.binner.register(ESP32, spindle_names(hello))
            if self._hello is not None:
                self.binner.add(ESP32, batch.neuron, np.asarray(batch.host_s) - self.t0)

    def _take_raw(self):
        receiver = self.sources.get(ESP32)
        for batch in self.raw.take():
            if batch.host_s is not None and receiver is not None and receiver.hello is not None:
                for tap in self.taps:
                    tap("stretch", np.asarray(batch.host_s) - self.t0, batch.values,
                        receiver.hello)  # fmt: skip

    def _keep(self, first, counts):
        self._history.append((first, counts))
        horizon = first + counts.shape[1] - int(self.history_s * 1000 / self.live.bin_ms)
        while self._history and self._history[0][0] + self._history[0][1].shape[1] <= horizon:
            self._history.popleft()

    def _bins_since(self, t_s):
        """The kept bins from the one holding t_s on, as one (channels, n) array."""
        start = int(np.floor(t_s * 1000 / self.live.bin_ms))
        parts = []
        for first, counts in self._history:
            lo = max(0, start - first)
            if lo < counts.shape[1]:
                parts.append(counts[:, lo:])
        if not parts:
            return np.zeros((len(self.live.channels), 0), dtype=np.float32)
        return np.concatenate(parts, axis=1)

    def _on_segment(self, kind, t, now):
        if kind == "start":
            self.live.reset()
            self._fed = []
            # contact_s: the onset sample's time (the samples' and bins' clock); onset_s:
            # when the loop saw it
            self.trial = {"index": len(self.trials), "window_start_s": t,
                          "contact_s": self.segmenter.onset_s, "onset_s": now,
                          "onset_clock_s": self.t0 + now}  # fmt: skip
            self.on_event("start", dict(self.trial))
            self._feed(self._bins_since(max(0.0, t)), now)
        elif kind == "cancel":
            self._trial_over()
            self.on_event("cancel", {"t": t})
        elif kind == "end" and self.trial is not None:
            self.trial["release_s"] = t
            self._finish(now)

    def _feed(self, counts, now=None):
        self._fed.append(counts)
        if self.early_confidence is None or self.trial is None or "early" in self.trial:
            self.live.feed(counts)
            return
        for k in range(counts.shape[1]):  # bin by bin, until one decides the trial
            self.live.feed(counts[:, k : k + 1])
            name, confidence, _ = self.live.decision()
            if confidence >= self.early_confidence:
                self.trial["early"] = {"decision": name, "confidence": confidence, "t": now}
                self.on_event("early", dict(self.trial))
                self.live.feed(counts[:, k + 1 :])
                return

    def _finish(self, now):
        info = self._emit_decision("final", now)
        self.trials.append(info)
        self.trial_inputs.append(np.concatenate(self._fed, axis=1) if self._fed else None)
        self._trial_over()

    def _trial_over(self):
        self.trial = None
        if self._next_live is not None:  # the trial a lost source interrupted: the fallback's now
            self.live, self._next_live = self._next_live, None

    def _emit_decision(self, kind, now):
        name, confidence, spikes = self.live.decision()
        info = dict(self.trial, decision=name, confidence=confidence, output_spikes=spikes,
                    bins=self.live.bins, t=now)  # fmt: skip
        if kind == "final":
            info["decision_latency_ms"] = 1000 * (now - info["release_s"])
        self.on_event(kind, info)
        return info

    # --- status -----------------------------------------------------------------------------

    def _check_sources(self, now):
        for name, source in self.sources.items():
            if name not in self._lost and getattr(source, "lost", False):
                self._lost.add(name)
                self._release(name, now)
                self.on_event("source-lost", {"source": name, "t": now})
                if name in self._fallbacks:
                    self._fall_back(name, now)

    def _fall_back(self, name, now):
        """The lost source's fallback classifies from now on; the trial in progress, re-fed
        to it from its start, is judged by it and the main model's bins before the loss."""
        fallback = self._fallbacks.pop(name)
        self._fallbacks.clear()  # the others read this source: none is trained without both
        if self.trial is not None:
            fallback.reset()
            for counts in self._fed:
                fallback.feed(counts)
            self.live, self._next_live = JointDecision(self.live, fallback), fallback
        else:
            self.live = fallback
        self.on_event("fallback", {"source": name, "t": now, "in_progress": self.trial is not None})

    def _release(self, name, now):
        """A lost DAQ or skin reads zero from now on: the encoder holds each sample's
        currents until the next one, and an unplugged sensor must not keep its receptors
        firing at the last force it sent. Two zero samples, one sample period apart: the
        first ends the held force, the second the RA neurons' rate of change to it."""
        encoded = {"optoforce": ["fingertip"], "skin": [s for s in self.encoder.sources
                                                        if s.startswith("cell")]}  # fmt: skip
        for source in encoded.get(name, ()):
            s = self.encoder.sources[source]
            times = np.array([now, now + s.min_interval_s])
            self.encoder.push(source, times, np.zeros((2, len(s.channel_ids))))

    def status(self, now):
        out = {"t": now, "late_samples": self.encoder.late_samples,
               "late_spikes": self.binner.late_spikes}  # fmt: skip
        received = {"optoforce": self.fingertip.received, "skin": self.skin.received,
                    ESP32: self.spikes.received}  # fmt: skip
        last_t, last = self._last_status
        for name, source in self.sources.items():
            entry = {"received": received.get(name, 0), "lost": name in self._lost}
            # per second since the last status: samples (DAQ, skin) or frames (ESP32)
            entry["rate_hz"] = (entry["received"] - last.get(name, 0)) / max(now - last_t, 1e-9)
            if name == ESP32:
                stats = source.stats
                entry.update(resets=stats.resets, faulted=sorted(stats.faulted),
                             aligned=source.alignment.ready)  # fmt: skip
                counters = source.counters()
                entry.update({k: counters.get(k, 0) for k in ESP32_COUNTERS})
                reported = stats.last_status  # the device's own count of the slots it missed
                entry["missed_samples"] = 0 if reported is None else reported.missed_samples
            else:
                entry.update(source.counters())
            out[name] = entry
        self._last_status = (now, received)
        return out
