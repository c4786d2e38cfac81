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


def add_visualizer(builder: DiagramBuilder, config, station: StationHandles,
                   meshcat: Meshcat) -> VisualizerHandles:
    """Draw the station's scene graph into ``meshcat`` every ``config.publish_period_s``."""
    params = MeshcatVisualizerParams()
    params.publish_period = config.publish_period_s
    vis = MeshcatVisualizer.AddToBuilder(builder, station.scene_graph, meshcat, params)
    return VisualizerHandles(meshcat, vis)
