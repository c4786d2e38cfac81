"""Resource estimate of a scenario, checked before anything is built (no pydrake).

Values that are legal numbers can still ask for the impossible: logging at 1e9 Hz for 20 s
needs 474 GB, a plant step of 1e-12 s needs 2e13 steps. :func:`estimate` counts, for a run of
``duration_s``, the discrete steps of every periodic part (plant, controller, hand, supervisor,
force control, patient, estimator) and the bytes of everything kept in memory (loggers, the
sampled reference, the recorder's buffer); :func:`check_budget` raises
:class:`~iras_drake.errors.ConfigError` naming the costliest field and its estimate when a run
would exceed :data:`MAX_STEPS` steps or :data:`MAX_BYTES` bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

from iras_drake.errors import ConfigError

#: At most this many periodic updates in one run (at >= 5 us each, about half an hour).
MAX_STEPS = 3e8
#: At most this much memory for logs, references and buffers (bytes).
MAX_BYTES = 2e9
#: Floats logged per logging sample (state 20, desired state 20, actuation 10, flags 10, wrench 12
#: and the mode-specific signals), 8 bytes each.
LOGGED_FLOATS = 120
#: Floats per recorded frame (the trial table) and per reference sample (q, v, a of 10 joints).
RECORDED_FLOATS = 80
REFERENCE_FLOATS = 30


@dataclass
class Estimate:
    """What a run would cost: ``steps`` (field -> updates) and ``bytes`` (field -> bytes)."""

    duration_s: float
    steps: dict[str, float]
    bytes: dict[str, float]

    @property
    def total_steps(self) -> float:
        """All periodic updates."""
        return sum(self.steps.values())

    @property
    def total_bytes(self) -> float:
        """All memory, bytes."""
        return sum(self.bytes.values())


def run_duration_s(scenario) -> float:
    """The duration a run of ``scenario`` lasts by default, s (the reference's; 60 s when only a
    model or a file knows it)."""
    tr = getattr(scenario.mode, "trajectory", None)
    return float(tr.duration_s) if tr is not None and tr.duration_s and tr.duration_s > 0 else 60.0


def estimate(scenario, duration_s: float | None = None) -> Estimate:
    """The steps and bytes of a run of ``scenario`` lasting ``duration_s`` (default: its own)."""
    d = run_duration_s(scenario) if duration_s is None else float(duration_s)
    steps = {
        "plant.time_step_s": d / scenario.plant.time_step_s,
        "controller.rate_hz": d * scenario.controller.rate_hz,
        "hand.rate_hz": d * scenario.hand.rate_hz if scenario.hand.mode != "none" else 0.0,
        "supervisor.period_s": d / scenario.supervisor.period_s,
        "force_control.period_s": d / scenario.force_control.period_s,
        "haptic_cue.period_s": d / scenario.haptic_cue.period_s,
        "logging.rate_hz": d * scenario.logging.rate_hz,
    }
    by = {"logging.rate_hz": d * scenario.logging.rate_hz * LOGGED_FLOATS * 8.0}
    if getattr(scenario.mode, "trajectory", None) is not None:
        by["mode.trajectory.rate_hz"] = d * scenario.mode.trajectory.rate_hz * REFERENCE_FLOATS * 8.0 * 2
    if getattr(scenario, "patient", None) is not None:
        steps["patient.update_period_s"] = d / scenario.patient.update_period_s
    if getattr(scenario, "recorder", None) is not None:
        steps["recorder.rate_hz"] = d * scenario.recorder.rate_hz
        by["recorder.rate_hz"] = d * scenario.recorder.rate_hz * RECORDED_FLOATS * 8.0
    if getattr(scenario.mode, "estimator_rate_hz", None) is not None:
        steps["mode.estimator_rate_hz"] = d * scenario.mode.estimator_rate_hz
    if getattr(scenario, "visualizer", None) is not None and scenario.visualizer.enabled:
        steps["visualizer.publish_period_s"] = d / scenario.visualizer.publish_period_s
    return Estimate(d, steps, by)


def _size(n: float) -> str:
    for unit, f in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= f:
            return f"{n / f:.3g} {unit}"
    return f"{n:.0f} bytes"


def _field_value(scenario, name: str):
    obj = scenario
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


def check_budget(scenario, duration_s: float | None = None, where: str | None = None) -> Estimate:
    """Raise :class:`ConfigError` when a run would need more than :data:`MAX_STEPS` updates or
    :data:`MAX_BYTES` of memory; the message names the costliest field, its value and the
    estimate (e.g. "logging at 1e9 Hz for 20 s would need 9.6e+12 bytes")."""
    est = estimate(scenario, duration_s)
    d = est.duration_s
    if est.total_bytes > MAX_BYTES:
        name = max(est.bytes, key=est.bytes.get)
        raise ConfigError(f"a {d:g} s run would need {_size(est.total_bytes)} of memory "
                          f"({_size(est.bytes[name])} for this field; at most {_size(MAX_BYTES)})",
                          file=where, field=name, value=_field_value(scenario, name))
    if est.total_steps > MAX_STEPS:
        name = max(est.steps, key=est.steps.get)
        raise ConfigError(f"a {d:g} s run would need {est.total_steps:.3g} discrete updates "
                          f"({est.steps[name]:.3g} for this field; at most {MAX_STEPS:.0e})",
                          file=where, field=name, value=_field_value(scenario, name))
    return est


__all__ = ["MAX_STEPS", "MAX_BYTES", "Estimate", "estimate", "check_budget", "run_duration_s"]


#: Cost per unit of a field for :func:`check_cost`: (kind, per) -- ``rate`` fields cost ``value``
#: per second, ``period`` fields ``1 / value`` per second; ``bytes`` per update (0: steps only).
_COST: dict[str, tuple[str, float]] = {
    "plant.time_step_s": ("period", 0.0),
    "controller.rate_hz": ("rate", 0.0),
    "hand.rate_hz": ("rate", 0.0),
    "logging.rate_hz": ("rate", LOGGED_FLOATS * 8.0),
    "trajectory.rate_hz": ("rate", REFERENCE_FLOATS * 8.0 * 2),
    "recorder.rate_hz": ("rate", RECORDED_FLOATS * 8.0),
    "mode.estimator_rate_hz": ("rate", 0.0),
}
#: The run length the range messages quote (the built-in trajectory's default), s.
QUOTED_DURATION_S = 20.0


def check_cost(field: str, value: float, lo: float, hi: float, unit: str) -> None:
    """A range check of a rate or period field whose refusal quotes what the value would cost in
    a :data:`QUOTED_DURATION_S` run (e.g. ``logging.rate_hz = 1e9``: "... would need 19.2 TB")."""
    import math

    ok = (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
          and lo <= value <= hi)
    if ok:
        return
    why = f"must be a number in [{lo:g}, {hi:g}] {unit}"
    kind, per = _COST.get(field, ("rate", 0.0))
    if isinstance(value, int | float) and math.isfinite(value) and value > 0:
        n = QUOTED_DURATION_S * (value if kind == "rate" else 1.0 / value)
        cost = f"{n:.3g} updates" + (f" and {_size(n * per)} of memory" if per else "")
        what = f"at {value:g} Hz" if kind == "rate" else f"with a {value:g} s step"
        why += f"; a {QUOTED_DURATION_S:g} s run {what} would need {cost}"
    raise ConfigError(why, field=field, value=value)
