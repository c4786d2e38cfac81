"""The visualizer part: Meshcat drawing of the trainer (view only)."""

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


def local_meshcat(port: int | None = None) -> Meshcat:
    """A Meshcat bound to localhost only (Meshcat has no authentication)."""
    return Meshcat(MeshcatParams(host="localhost", port=port) if port is not None
                   else MeshcatParams(host="localhost"))


def add_visualizer(builder: DiagramBuilder, config, station: StationHandles,
                   meshcat: Meshcat) -> VisualizerHandles:
    """Draw the station's scene graph into ``meshcat`` every ``config.publish_period_s``."""
    params = MeshcatVisualizerParams()
    params.publish_period = config.publish_period_s
    vis = MeshcatVisualizer.AddToBuilder(builder, station.scene_graph, meshcat, params)
    return VisualizerHandles(meshcat, vis)
