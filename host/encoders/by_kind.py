"""Any hand's streams -> receptor spikes, chosen by what each channel measures (its kind,
dataset/kinds.py), with the paper's receptor models. The paper's own hand keeps its encoders
(hand.py, spindle.py via trial.py); this serves every other layout: taxel arrays, joint
encoders, a different number of fingertips.

Per channel, from its samples x_j at times t_j, held until the next sample on 1 ms steps
(before the first: 0, or an SA neuron's bias, under which it starts at rest):

    force, pressure, shear   p = |x - x_0|, x_0 the trial's first sample (a tare: a reading
                             that falls under pressure counts as well as one that rises)
                             SA (izhikevich.SA)  I = I_SA p / s_p + b_SA
                             RA (izhikevich.RA)  I = g_r |dp/dt|
    vibration                RA  I = g_r |dx/dt|
    temperature (C)          the thermoreceptor: currents.thermo_current, the paper's tuning
    angle, length            spindle Ia and II afferents (the firmware's code, spindle.py) of
                             L = clip((x - lo) / (hi - lo), 0, 1)
    events                   x_j events of the channel at t_j, as spikes
    none                     not encoded

dp/dt is currents.ra_current's: |p_j - p_j-1| / max(t_j - t_j-1, 1 / rate_hz), 0 for the
first sample. I_SA = 30 and I_RA = 20 mV/ms sit in the range the paper's hand's receptors
get at the top of theirs (fingertip SA at 6 N; the thermoreceptor's I_max is 20).

Calibration (`fit`, from the trials being encoded, no labels used; stored in the spike
tensor's meta and in a model file's inputs, so that scoring new data encodes it alike):

    s_p, s_r   the 99th percentile of p and of the rate over every sample of the stream's
               channels of one kind, pooled: a taxel that was never touched must not get
               the gain of its own noise
    m_r        the median of the rate, likewise: most samples are at rest or holding, so
               it is the sensor's noise differentiated
    g_r        min(I_RA / s_r, RA_QUIET / m_r): as the paper's hand's RA gains are chosen
               (currents.py), the noise stays below the RA neuron's rheobase (0.66 mV/ms):
               RA_QUIET = 0.17 mV/ms, so that Gaussian noise's 99th percentile, 3.8 times
               its median magnitude, drives 0.65
    b_SA       clip(R_SA - I_SA p_th / s_p, 0, b_max): the SA threshold at p_th = 4 sigma_p,
               four times the noise of p, as the paper's hand's fingertip SA threshold is
               (0.04 N, four times a noisy OptoForce's 10 mN; currents.py). sigma_p =
               sqrt(2) m_r T_s / 0.954 (white noise of deviation sigma has a median
               sample-to-sample change of 0.954 sigma, and p = |x - x_0| holds two samples'
               noise); T_s the stream's sample period; R_SA the SA rheobase (3.8 mV/ms);
               b_max the paper's fingertip bias (3.6 mV/ms), so that firing needs some
               drive. A sensor whose readings mostly do not change at all (m_r = 0, a
               quantised one) gets b_max: its SA neurons fire from its first step of
               pressure. Across the simulated hand's fingertips encoded by kind this
               lifted the SNN by 1-5 points, on the iCub recordings by 5.6
               (docs/evaluation/snn-recipe, eighth round); calibrations of version 1
               have no b_SA (0)
    lo, hi     per angle or length channel, its minimum and maximum

Input neurons: per stream, per channel, its receptors in the order above, named
"<stream>.<channel>.<SA|RA|thermo|Ia|II|events>"; each neuron's group (the sensor set that
--sensors selects) is its stream's name.
"""

import numpy as np

from ..dataset.kinds import (
    EVENTS,
    NONE,
    PROPRIOCEPTION,
    TEMPERATURE,
    TOUCH,
    VIBRATION,
    stream_kinds,
)
from ..dataset.trial import DatasetError
from . import izhikevich
from .currents import DEFAULT_GAINS, ra_current, thermo_current
from .spindle import encode_stretch

I_SA, I_RA = 30.0, 20.0  # mV/ms at the calibration's scale
RA_QUIET = 0.17  # mV/ms: what the typical (median) rate of change may drive
SA_NOISE_MARGIN = 4.0  # the SA threshold in units of p's noise (b_SA above)
SA_BIAS_MAX = DEFAULT_GAINS.sa_fingertip_bias  # mV/ms
SCALE_PERCENTILE = 99.0
CALIBRATION_FORMAT = "by-kind"
RECEPTORS = {
    **{k: ("SA", "RA") for k in TOUCH},
    VIBRATION: ("RA",),
    TEMPERATURE: ("thermo",),
    **{k: ("Ia", "II") for k in PROPRIOCEPTION},
    EVENTS: ("events",),
    NONE: (),
}
_MODEL = {"SA": izhikevich.SA, "RA": izhikevich.RA, "thermo": izhikevich.RA}


def encoded_streams(described):
    """{stream: kinds} of a manifest's stream descriptions, the streams with a channel to
    encode; DatasetError naming a channel whose kind is unknown, or when none is left."""
    out = {}
    for name, d in described.items():
        kinds = stream_kinds(name, d)
        if d.get("sources"):
            raise DatasetError("stream %r interleaves several sources: only the paper's skin "
                               "stream may (encoders/trial.py)" % name)  # fmt: skip
        if any(k != NONE for k in kinds):
            out[name] = kinds
    if not out:
        raise DatasetError("no stream has a channel to encode (all kinds are 'none')")
    return out


def neurons(calibration):
    """(names, groups) of the input neurons of a calibration's streams (module docstring)."""
    names, groups = [], []
    for stream, cal in calibration["streams"].items():
        for channel, kind in zip(cal["channels"], cal["kinds"]):
            for receptor in RECEPTORS[kind]:
                names.append("%s.%s.%s" % (stream, channel, receptor))
                groups.append(stream)
    return names, groups


def duration_s(trial):
    """The time the encoding covers: up to one sample period after a stream's last sample
    (the last sample holds that long)."""
    ends = [float(s.t[-1]) + (1.0 / s.rate_hz if s.rate_hz > 0 else 0.0)
            for s in trial.streams.values() if len(s.t)]  # fmt: skip
    return max(ends, default=0.0)


def _touch(stream):
    values = np.asarray(stream.values, dtype=np.float64)
    return np.abs(values - values[:1]) if len(values) else values


def _rate(stream, values):
    period = 1.0 / stream.rate_hz if stream.rate_hz > 0 else 0.0
    return ra_current(np.asarray(stream.t, dtype=np.float64), values, 1.0,
                      min_interval_s=period)[0].astype(np.float64)  # fmt: skip


def _pooled(parts):
    return np.concatenate([p.ravel() for p in parts]) if parts else np.zeros(0)


def _scale(parts):
    """The calibration's percentile of every value in parts (1 where they are all zero)."""
    values = _pooled(parts)
    s = float(np.percentile(values, SCALE_PERCENTILE)) if values.size else 0.0
    return s if s > 0 else 1.0


def _rate_gain(parts):
    """g_r of the module docstring from the pooled rates of change."""
    values = _pooled(parts)
    gain = I_RA / _scale(parts)
    floor = float(np.median(values)) if values.size else 0.0
    return min(gain, RA_QUIET / floor) if floor > 0 else gain


def _sa_bias(parts, touch_scale, period_s):
    """b_SA of the module docstring from the pooled rates of change of p."""
    values = _pooled(parts)
    m_r = float(np.median(values)) if values.size else 0.0
    sigma_p = np.sqrt(2.0) * m_r * period_s / 0.954
    b = izhikevich.SA_RHEOBASE - I_SA * SA_NOISE_MARGIN * sigma_p / touch_scale
    return float(np.clip(b, 0.0, SA_BIAS_MAX))


def fit(trials, described):
    """The calibration (a JSON-able dict) of streams so described, from an iterable of trials."""
    streams = encoded_streams(described)
    touch = {n: {} for n in streams}
    rates = {n: {} for n in streams}
    lo = {n: None for n in streams}
    hi = {n: None for n in streams}
    for trial in trials:
        for name, kinds in streams.items():
            stream = trial.streams.get(name)
            if stream is None or not len(stream.t):
                continue
            kinds = np.array(kinds)
            values = np.asarray(stream.values, dtype=np.float64)
            p = _touch(stream)
            for kind in set(kinds.tolist()):
                cols = kinds == kind
                if kind in TOUCH:
                    touch[name].setdefault(kind, []).append(p[:, cols])
                    rates[name].setdefault(kind, []).append(_rate(stream, p[:, cols]))
                elif kind == VIBRATION:
                    rates[name].setdefault(kind, []).append(_rate(stream, values[:, cols]))
            lo[name] = values.min(0) if lo[name] is None else np.minimum(lo[name], values.min(0))
            hi[name] = values.max(0) if hi[name] is None else np.maximum(hi[name], values.max(0))
    out = {}
    for name, kinds in streams.items():
        if lo[name] is None:
            raise DatasetError("stream %r: no trial has samples of it to calibrate on" % name)
        rate_hz = float(described[name].get("rate_hz") or 0.0)
        period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        scale = {k: _scale(v) for k, v in touch[name].items()}
        out[name] = {
            "channels": list(described[name]["channels"]),
            "kinds": list(kinds),
            "touch_scale": scale,
            "rate_gain": {k: _rate_gain(v) for k, v in rates[name].items()},
            "sa_bias": {k: _sa_bias(rates[name][k], scale[k], period) for k in scale},
            "low": lo[name].tolist(),
            "high": hi[name].tolist(),
        }
    return {"format": CALIBRATION_FORMAT, "version": 2, "streams": out}


def check_calibration(calibration, described):
    """DatasetError unless `calibration` is fit()'s for streams so described."""
    ok = isinstance(calibration, dict) and calibration.get("format") == CALIBRATION_FORMAT
    streams = calibration.get("streams") if ok else None
    if not isinstance(streams, dict):
        raise DatasetError("not a %s encoder calibration" % CALIBRATION_FORMAT)
    found = encoded_streams(described)
    for name, cal in streams.items():
        if name not in found:
            raise DatasetError("the data has no stream %r, which the encoding reads" % name)
        channels = list(described[name]["channels"])
        if cal.get("channels") != channels or cal.get("kinds") != found[name]:
            raise DatasetError("stream %r: its channels or their kinds differ from the "
                               "encoding's" % name)  # fmt: skip


def _held(t_ms, currents, n_steps, before):
    """(n_steps, channels): row k the current of the last sample at or before step k, and
    `before` (channels,) where no sample has come yet."""
    k = np.searchsorted(t_ms, np.arange(n_steps), side="right") - 1
    out = currents[np.maximum(k, 0)]
    out[k < 0] = before
    return out


def _receptor_spikes(stream, kinds, cal, n_steps):
    """(neuron offsets within the stream, step) of every spike of the stream's Izhikevich
    receptors (SA, RA, thermo); _other_spikes gives the spindle and event neurons'."""
    t_ms = (np.asarray(stream.t, dtype=np.float64) * 1000.0).round()
    x = np.asarray(stream.values, dtype=np.float64)
    p = _touch(stream)
    currents, params, offsets, biases = [], [], [], []
    offset = 0
    for c, kind in enumerate(kinds):
        for receptor in RECEPTORS[kind]:
            bias = 0.0
            if receptor == "SA":
                bias = cal.get("sa_bias", {}).get(kind, 0.0)  # version 1: none
                current = I_SA * p[:, c] / cal["touch_scale"][kind] + bias
            elif receptor == "RA":
                signal = p[:, c : c + 1] if kind in TOUCH else x[:, c : c + 1]
                current = cal["rate_gain"][kind] * _rate(stream, signal)[:, 0]
            elif receptor == "thermo":
                current = thermo_current(x[:, c])
            else:
                offset += 1
                continue
            currents.append(current)
            params.append(_MODEL[receptor])
            offsets.append(offset)
            biases.append(bias)
            offset += 1
    if not currents:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    biases = np.array(biases, dtype=np.float32)
    held = _held(t_ms, np.stack(currents, axis=1), n_steps, biases)
    population = izhikevich.Population(params, biases)  # at rest under the bias
    step, neuron = izhikevich.simulate(held, params, population=population)
    return np.asarray(offsets, dtype=np.int64)[neuron], step


def encode_trial(trial, calibration, seed=0):
    """(neuron, time_s) of every input neuron (neurons() order) over the trial."""
    n_steps = int(np.ceil(duration_s(trial) * 1000.0 - 1e-9))
    neuron, time_s, base = [], [], 0
    for name, cal in calibration["streams"].items():
        kinds = cal["kinds"]
        width = sum(len(RECEPTORS[k]) for k in kinds)
        stream = trial.streams.get(name)
        if stream is not None and len(stream.t):
            ids, steps = _receptor_spikes(stream, kinds, cal, n_steps)
            neuron.append(base + ids)
            time_s.append(steps / 1000.0)
            ids, times = _other_spikes(stream, kinds, cal, seed)
            neuron.append(base + ids)
            time_s.append(times)
        base += width
    if not neuron:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(neuron), np.concatenate(time_s)


def _other_spikes(stream, kinds, cal, seed):
    """(neuron offsets within the stream, time_s) of its spindle and event neurons."""
    t = np.asarray(stream.t, dtype=np.float64)
    x = np.asarray(stream.values, dtype=np.float64)
    offset, spindle_cols, spindle_at = 0, [], []
    neuron, time_s = [], []
    for c, kind in enumerate(kinds):
        if kind in PROPRIOCEPTION:
            spindle_cols.append(c)
            spindle_at.append(offset)
        elif kind == EVENTS:
            counts = np.maximum(np.round(x[:, c]), 0).astype(np.int64)
            neuron.append(np.full(int(counts.sum()), offset, dtype=np.int64))
            time_s.append(np.repeat(t, counts))
        offset += len(RECEPTORS[kind])
    if spindle_cols:
        low = np.asarray(cal["low"])[spindle_cols]
        span = np.maximum(np.asarray(cal["high"])[spindle_cols] - low, 1e-12)
        lengths = np.clip((x[:, spindle_cols] - low) / span, 0.0, 1.0)
        ids, times = encode_stretch(t, lengths, seed=seed)
        at = np.asarray(spindle_at, dtype=np.int64)
        neuron.append(at[ids // 2] + ids % 2)  # Ia then II of each channel
        time_s.append(times)
    if not neuron:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(neuron), np.concatenate(time_s)
