"""Acquisition in simulation (1.2, 3.2.5): a synthetic surgeon's planned trial drives the hand on
the trainer of the ``acquisition`` scenario, and the recorder records what the plant did."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from iras_drake.data.trial import Event, Trial, TrialMeta
from iras_drake.diagram import BuiltDiagram, TrialPlan
from iras_drake.scenario import RecorderConfig, Scenario, load_scenario, scenarios_dir


def acquisition_scenario(rate_hz: float = 100.0, hold: str | None = None,
                         base: Scenario | None = None) -> Scenario:
    """``diagrams/acquisition.yaml`` (or ``base``, which must be an acquisition scenario) with the
    recorder at ``rate_hz`` and, if given, ``hold`` (``gravity_off`` or ``passive_mode``)."""
    sc = base if base is not None else load_scenario(scenarios_dir() / "acquisition.yaml")
    if sc.kind != "acquisition":
        from iras_drake.errors import ConfigError

        raise ConfigError("acquisition needs an acquisition scenario (mode: {kind: acquisition}; see "
                          "diagrams/acquisition.yaml)", field="mode.kind", value=sc.kind)
    acq = sc.mode if hold is None else dataclasses.replace(sc.mode, hold=hold)
    return dataclasses.replace(sc, mode=acq, recorder=RecorderConfig(rate_hz=rate_hz))


def acquire(built: BuiltDiagram, plan: Trial, path: str | Path, meta: TrialMeta | None = None,
            duration_s: float | None = None, progress=None) -> Path:
    """Run one acquisition of ``plan`` on ``built`` (a fresh context) and record it to ``path``.

    ``meta`` defaults to the plan's (its ``extra`` gains ``"acquired": True``); the plan's events
    are written with the trial (``info["source"] = "plan"``, ``info["frame"]`` at the recorder's
    rate). ``progress(t, total)`` is called about once per simulated second. Returns the path.
    """
    rec = built.recorder
    total = float(plan.time[-1] if duration_s is None else min(duration_s, plan.time[-1]))
    m = meta or TrialMeta(**{**vars(plan.meta), "extra": dict(plan.meta.extra)})
    m.extra["acquired"] = True
    m.extra["plan_rate_hz"] = plan.meta.rate_hz
    m.extra.pop("segments", None)  # frame numbers of the plan do not apply at the recorder's rate
    ctx = built.create_context(TrialPlan.of_trial(plan))
    sim = built.simulator(ctx)
    rec.start(path, m, labels=True)
    try:
        sim.Initialize()
        t = 0.0
        while t < total - 1e-12:
            t = min(total, t + 1.0)
            sim.AdvanceTo(t)
            if progress:
                progress(t, total)
    except BaseException:
        rec.abort()
        raise
    r = rec.rate_hz
    # the surgeon's planned events (a patient model in the diagram adds its own, simulated ones)
    events = [Event(e.time, e.kind, e.arm, e.position,
                    {**e.info, "source": "plan", "frame": int(np.ceil(e.time * r - 1e-9))})
              for e in plan.events if e.time <= total]
    m.landmarks = rescaled_landmarks(plan, r, rec.frames_recorded)
    return rec.stop(m, events)


def rescaled_landmarks(plan: Trial, rate_hz: float, n_frames: int) -> dict[str, int]:
    """The plan's ``<subtask>_start``/``_end`` frames at the recorder's rate: a subtask starting at
    plan frame k starts at the first recorded frame at or after time k / plan rate (the labels are
    held from the plan's frames)."""
    starts = {}
    for name in plan.meta.subtask_names:
        k = plan.meta.landmarks.get(f"{name}_start")
        if k is not None:
            j = int(np.ceil(plan.time[k] * rate_hz - 1e-9))
            if j < n_frames:
                starts[name] = j
    out: dict[str, int] = {}
    order = sorted(starts, key=starts.get)
    for i, name in enumerate(order):
        out[f"{name}_start"] = starts[name]
        out[f"{name}_end"] = (starts[order[i + 1]] - 1) if i + 1 < len(order) else n_frames - 1
    return out
