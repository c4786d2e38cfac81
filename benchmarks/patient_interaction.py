"""Cost of the virtual patient: the trainer plant simulated with and without the patient (same run).

Prints one JSON object on the last line: ``rtf_without_patient`` and ``rtf_with_patient`` (real-time
factors of 1 s of simulation: simulated time / CPU time of this process, which the other jobs on a
shared machine disturb less than wall time), ``slowdown`` (their ratio), and ``us_per_sample``
(CPU time of one PatientModel.update, pure Python, median of the timed loop) with
``update_period_s``. The tips rest in tissue (right hook 5 mm into the liver) so the contact
path runs every sample.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def build(with_patient: bool, period: float):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from iras_drake.diagram.patient import add_patient
    from iras_drake.patient.config import PatientConfig
    from iras_drake.systems.trainer_plant import add_trainer_plant
    from iras_drake.trainer.config import PlantConfig
    from iras_drake.trainer.kinematics import joints_from_tip_world

    builder = DiagramBuilder()
    parts = add_trainer_plant(builder, PlantConfig(gravity=False), n_force_inputs=1)
    builder.Connect(builder.AddSystem(ConstantVectorSource(np.zeros(10))).get_output_port(), parts.actuation)
    if with_patient:
        h = add_patient(builder, PatientConfig(update_period_s=period), parts.state)
        builder.Connect(h.tissue_force, parts.generalized_force_inputs[0])
    else:
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(10)))
        builder.Connect(zero.get_output_port(), parts.generalized_force_inputs[0])
    if parts.friction is not None:
        f0 = builder.AddSystem(ConstantVectorSource(np.zeros(10)))
        builder.Connect(f0.get_output_port(), parts.friction.GetInputPort("haptic_force_desired"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    q0 = np.concatenate([joints_from_tip_world([-0.05, 0.0, -0.08], "left"),
                         joints_from_tip_world([0.0, 0.075, -0.165], "right")])
    parts.plant.SetPositions(parts.plant.GetMyMutableContextFromRoot(ctx), parts.permutation.T @ q0)
    return sim


def rtf(sim, duration: float) -> float:
    sim.Initialize()
    t0 = time.process_time()
    sim.AdvanceTo(duration)
    return duration / (time.process_time() - t0)


def main() -> None:
    from iras_drake.patient.interaction import PatientModel
    from iras_drake.patient.scene import load_scene
    from iras_drake.trainer.kinematics import joints_from_tip_world

    period = 0.002
    print("building diagrams ...", file=sys.stderr)
    without = rtf(build(False, period), 1.0)
    print(f"  without patient: {without:.2f}x real time", file=sys.stderr)
    with_p = rtf(build(True, period), 1.0)
    print(f"  with patient:    {with_p:.2f}x real time", file=sys.stderr)
    model = PatientModel(load_scene())
    x = np.concatenate([joints_from_tip_world([0.0, -0.002, -0.170], "left"),
                        joints_from_tip_world([0.0, 0.075, -0.165], "right"), np.zeros(10)])
    s = model.initial_state()
    times = []
    for k in range(2000):
        t0 = time.process_time()
        s = model.update(s, k * period, x, k % 400 < 200, (0, 1))
        times.append(time.process_time() - t0)
    print(json.dumps({"rtf_without_patient": round(without, 3), "rtf_with_patient": round(with_p, 3),
                      "slowdown": round(without / with_p, 3),
                      "us_per_sample": round(float(np.median(times)) * 1e6, 1),
                      "update_period_s": period}))


if __name__ == "__main__":
    main()
