"""Fault plans for the hardware-in-the-loop run: what goes wrong, and when.

SPEC is comma-separated key=value items, keys repeatable where a list makes sense:
  ber=P            bit error rate on the device -> host line (per bit)
  drop=P           probability that a byte on that line is lost
  host_ber=P       bit error rate on the host -> device line
  reset_at=T       the device resets (power cut and reboot) at T s; repeatable
  nack_sensor=I    sensor I stops answering from 1/3 to 2/3 of the run;
  nack_sensor=I@A-B   ... from A to B s (B empty: to the end); repeatable
  stuck_bus=T      a slave holds SDA low from T s until the firmware clocks it free; repeatable
  unplug=NAME@T    the live simulated hand only: the emulated "optoforce" DAQ or "skin"
                   adapter is unplugged at T s (its port vanishes)
Example: ber=1e-4,drop=1e-3,reset_at=10,nack_sensor=3
"""

from dataclasses import dataclass, field

UNPLUGGABLE = ("optoforce", "skin")


@dataclass
class FaultPlan:
    ber: float = 0.0
    drop: float = 0.0
    host_ber: float = 0.0
    reset_at: list = field(default_factory=list)
    nack: list = field(default_factory=list)  # [sensor, start_s, end_s]
    stuck: list = field(default_factory=list)
    unplug: list = field(default_factory=list)  # [name, t_s]
    slow_bus: list = field(default_factory=list)  # [extra_us per transfer, start_s, end_s]

    def describe(self):
        return {
            "ber": self.ber,
            "drop": self.drop,
            "host_ber": self.host_ber,
            "reset_at": self.reset_at,
            "nack_sensor": self.nack,
            "stuck_bus": self.stuck,
            "unplug": self.unplug,
            "slow_bus": self.slow_bus,
        }


def _probability(key, text):
    try:
        value = float(text)
    except ValueError:
        raise ValueError("%s=%s: not a number" % (key, text)) from None
    if not 0 <= value < 1:
        raise ValueError("%s=%s: a probability must be in [0, 1)" % (key, text))
    return value


def _time(key, text, duration):
    try:
        value = float(text)
    except ValueError:
        raise ValueError("%s=%s: not a time in seconds" % (key, text)) from None
    if not 0 <= value <= duration:
        raise ValueError("%s=%s: outside the run (0..%g s)" % (key, text, duration))
    return value


def parse_faults(spec, duration, n_sensors=5):
    """FaultPlan of a SPEC string; ValueError with a message naming the bad item."""
    plan = FaultPlan()
    for item in filter(None, (part.strip() for part in (spec or "").split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value:
            raise ValueError("%r: expected key=value" % item)
        if key in ("ber", "drop", "host_ber"):
            setattr(plan, key, _probability(key, value))
        elif key == "reset_at":
            plan.reset_at.append(_time(key, value, duration))
        elif key == "stuck_bus":
            plan.stuck.append(_time(key, value, duration))
        elif key == "unplug":
            name, _, at = value.partition("@")
            if name not in UNPLUGGABLE or not at:
                raise ValueError("unplug=%s: expected NAME@T, NAME one of %s"
                                 % (value, ", ".join(UNPLUGGABLE)))  # fmt: skip
            plan.unplug.append([name, _time(key, at, duration)])
        elif key == "slow_bus":
            extra, _, window = value.partition("@")
            try:
                extra_us = int(extra)
            except ValueError:
                raise ValueError("slow_bus=%s: expected US[@START-END]" % value) from None
            if not 0 < extra_us <= 100_000:
                raise ValueError("slow_bus=%s: 1..100000 us per transfer" % value)
            start, _, end = window.partition("-")
            t0 = _time(key, start, duration) if start else duration / 3
            t1 = _time(key, end, duration) if end else (duration + 1 if start else 2 * duration / 3)
            plan.slow_bus.append([extra_us, t0, t1])
        elif key == "nack_sensor":
            sensor, _, window = value.partition("@")
            if not sensor.isdigit() or int(sensor) >= n_sensors:
                raise ValueError("nack_sensor=%s: sensors are 0..%d" % (value, n_sensors - 1))
            if window:
                start, _, end = window.partition("-")
                t0 = _time(key, start, duration)
                t1 = _time(key, end, duration) if end else duration + 1
            else:
                t0, t1 = duration / 3, 2 * duration / 3
            plan.nack.append([int(sensor), t0, t1])
        else:
            raise ValueError(
                "unknown fault %r (known: ber, drop, host_ber, reset_at, nack_sensor, stuck_bus, "
                "unplug, slow_bus)" % key
            )
    plan.reset_at.sort()
    plan.stuck.sort()
    return plan
