"""The patient part: the virtual patient's interaction (tissue force, events) and its drawing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import MatrixGain

from iras_drake.control.force_control import axis_radii
from iras_drake.patient.config import PatientConfig
from iras_drake.patient.scene import Scene
from iras_drake.patient.volume import scene_for
from iras_drake.systems.patient_interaction import PatientInteraction


@dataclass
class PatientHandles:
    """The patient's systems and the ports to connect (vectors in project order, SI)."""

    scene: Scene
    interaction: PatientInteraction
    drawing: object | None  # PatientScene, when a Meshcat was given
    footswitch: InputPort  # 1: > 0.5 pressed (unconnected: released)
    tool_id: InputPort  # 2: TOOLS index per arm (unconnected: left tool, hook electrode)
    tissue_force: OutputPort  # 10: generalized force to add to the plant's applied forces
    tissue_wrench: OutputPort  # 6: per arm Cartesian tip force, world frame, N
    duct_strain: OutputPort  # 1
    event_counts: OutputPort  # one count per EVENT_KINDS entry
    events: OutputPort  # abstract: tuple of Event
    patient_state: OutputPort  # abstract: InteractionState
    haptic_force_desired: OutputPort  # 10: tissue_force per axis (N; joint torque / contact radius)


def add_patient(builder: DiagramBuilder, config: PatientConfig | None, state: OutputPort,
                meshcat=None, scene: Scene | None = None) -> PatientHandles:
    """Add the patient, its ``state`` input connected to ``state`` (20: the trainer's q, v).

    ``meshcat`` (optional) gets the scene drawing; ``scene`` overrides the one the config names.
    The caller connects, per ``config.rendering``, ``tissue_force`` to the station's
    ``tissue_force`` (``direct``) or ``haptic_force_desired`` (per-axis N at each axis' contact
    radius, :func:`iras_drake.control.force_control.axis_radii`) to the force chain
    (``force_control``); and the footswitch and tool-id signals and the recorder's ``events``.
    """
    config = config or PatientConfig()
    scene = scene or scene_for(config)
    inter = builder.AddNamedSystem("patient_interaction", PatientInteraction(scene, config))
    builder.Connect(state, inter.GetInputPort("state"))
    per_axis = builder.AddNamedSystem("patient_haptic_force", MatrixGain(np.diag(1.0 / axis_radii())))
    builder.Connect(inter.GetOutputPort("tissue_force"), per_axis.get_input_port())
    drawing = None
    if meshcat is not None:
        from iras_drake.systems.patient_scene import PatientScene

        drawing = builder.AddNamedSystem("patient_scene", PatientScene(meshcat, scene, config))
        builder.Connect(inter.GetOutputPort("patient_state"), drawing.GetInputPort("patient_state"))
    return PatientHandles(
        scene, inter, drawing, inter.GetInputPort("footswitch"), inter.GetInputPort("tool_id"),
        inter.GetOutputPort("tissue_force"), inter.GetOutputPort("tissue_wrench"),
        inter.GetOutputPort("duct_strain"), inter.GetOutputPort("event_counts"),
        inter.GetOutputPort("events"),
        inter.GetOutputPort("patient_state"), per_axis.get_output_port(),
    )
