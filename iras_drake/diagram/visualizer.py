"""The visualizer part: Meshcat drawing of the trainer (view only).

A simulated station is drawn from its own SceneGraph. A device station has none in process: the
device is drawn from its *measured* positions through a visualisation-only plant and SceneGraph
(:func:`add_measured_scene`; the same URDF, nothing simulated), so what Meshcat shows is what the
encoders report. Meshcat stays view-only on localhost (:func:`local_meshcat`)."""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.framework import DiagramBuilder

from iras_drake.diagram.station import StationHandles


@dataclass
class VisualizerHandles:
    """The ``meshcat`` drawn into and the ``visualizer`` (record / publish replays on it)."""

    meshcat: Meshcat
    visualizer: MeshcatVisualizer


def local_meshcat(port: int | None = None, host: str | None = None) -> Meshcat:
    """The one way the project opens Meshcat: on ``127.0.0.1`` unless ``host`` is given (a host
    reachable from other machines is warned about on stderr). Drake's own default listens on every
    interface while printing ``localhost``; Meshcat has no authentication and no origin check, so
    it is view-only here (control goes through :mod:`iras_drake.web.control`). ``port`` None:
    Drake's first free port from 7000; 0: any free port."""
    from iras_drake.web.security import bind_host

    params = MeshcatParams()
    params.host = bind_host(host, what="Meshcat")
    if port is not None:
        params.port = int(port)
    return Meshcat(params)


def add_measured_scene(builder: DiagramBuilder, station: StationHandles, period_s: float):
    """A visualisation-only plant and SceneGraph posed by ``station.measured_state`` (the device's
    encoders), sampled every ``period_s``; the last good pose is kept while the link is faulted
    (the driver's outputs are NaN then). Returns the SceneGraph."""
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    from iras_drake.systems.device_station import MeasuredPositions
    from iras_drake.systems.trainer_plant import load_trainer_model

    scene = builder.AddNamedSystem("measured_scene_graph", SceneGraph())
    plant = MultibodyPlant(0.0)
    plant.set_name("measured_trainer")
    plant.RegisterAsSourceForSceneGraph(scene)
    load_trainer_model(plant, station.urdf)
    plant.Finalize()
    positions = builder.AddNamedSystem("measured_positions", MeasuredPositions(station.permutation, period_s))
    to_pose = builder.AddNamedSystem("measured_pose", MultibodyPositionToGeometryPose(plant))
    builder.Connect(station.measured_state, positions.get_input_port())
    builder.Connect(positions.get_output_port(), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), scene.get_source_pose_port(plant.get_source_id()))
    return scene


def add_visualizer(builder: DiagramBuilder, config, station: StationHandles,
                   meshcat: Meshcat) -> VisualizerHandles:
    """Draw the station's scene graph (a device's: its measured pose) into ``meshcat`` every
    ``config.publish_period_s``."""
    params = MeshcatVisualizerParams()
    params.publish_period = config.publish_period_s
    scene = station.scene_graph
    if scene is None:
        scene = add_measured_scene(builder, station, config.publish_period_s)
    vis = MeshcatVisualizer.AddToBuilder(builder, scene, meshcat, params)
    return VisualizerHandles(meshcat, vis)
