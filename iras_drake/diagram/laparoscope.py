"""The laparoscope part: the patient's visible anatomy, the scope's RgbdSensor (VTK), the trial
video and, with a Meshcat, the anatomy drawn and Meshcat's camera on the laparoscope.

See docs/architecture.md, "The laparoscope view", and :mod:`iras_drake.systems.laparoscope`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from iras_drake.conventions import TROCAR_POSITIONS
from iras_drake.diagram.patient import PatientHandles
from iras_drake.diagram.station import StationHandles
from iras_drake.patient.anatomy import Anatomy, build_anatomy
from iras_drake.patient.config import PatientConfig
from iras_drake.patient.volume import scene_for
from iras_drake.systems.laparoscope import (
    LaparoscopeHandles,
    MeshcatScopeCamera,
    RenderWorkerSpec,
    add_laparoscope,
    draw_anatomy,
)
from iras_drake.view.display import SceneDisplay
from iras_drake.view.scope import LaparoscopeConfig, check_view


@dataclass
class LaparoscopePart:
    """The laparoscope's handles: ``camera`` (RgbdSensor, images, video recorder), the
    ``anatomy`` it sees and ``view`` (Meshcat's camera follower; None without Meshcat)."""

    camera: LaparoscopeHandles
    anatomy: Anatomy
    view: MeshcatScopeCamera | None = None

    @property
    def video(self):
        """The trial video recorder, or None (video off)."""
        return self.camera.video


def add_laparoscope_part(builder: DiagramBuilder, config: LaparoscopeConfig, station: StationHandles,
                         patient: PatientHandles | None = None, meshcat=None,
                         publish_period_s: float = 1.0 / 30.0, plant_config=None,
                         patient_config: PatientConfig | None = None) -> LaparoscopePart:
    """Add the laparoscope ``config`` describes. The anatomy is the patient's scene (the built-in
    patient without one); a scope pose that sees none of it is a ConfigError here, before any
    simulation. With ``meshcat``, call after the patient part (its drawing is replaced by the
    smooth meshes). ``plant_config`` and ``patient_config`` rebuild the view in the render
    process (``config.video.process``)."""
    scene = patient.scene if patient is not None else scene_for(PatientConfig())
    ports = np.array(list(TROCAR_POSITIONS.values()) + [config.port], float)
    anatomy = build_anatomy(scene, ports)
    check_view(config, anatomy.sample_points())
    worker = None
    if config.video.enabled and config.video.process:
        from iras_drake.trainer.config import PlantConfig

        worker = RenderWorkerSpec(plant_config or PlantConfig(), config, patient_config or PatientConfig())
    display = None
    if config.video.enabled and not config.video.process:  # rendered in the loop: the changing parts too
        display = SceneDisplay.for_scene(scene, patient_config)
    camera = add_laparoscope(builder, station.scene_graph, config, anatomy,
                             patient.patient_state if patient is not None else None,
                             state=station.state, worker=worker, display=display)
    view = None
    if meshcat is not None:
        draw_anatomy(meshcat, anatomy, duct=patient is None)  # without a patient part: its duct too
        if config.meshcat_follows:
            view = builder.AddNamedSystem("laparoscope_view",
                                          MeshcatScopeCamera(meshcat, config, anatomy, publish_period_s))
    return LaparoscopePart(camera, anatomy, view)
