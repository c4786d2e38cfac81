"""``iras diagrams``: render every scenario in diagrams/ to an SVG graph of its Diagram."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from iras_drake.errors import ConfigError

NAME = "diagrams"
HELP = "render each scenario's Drake Diagram (diagrams/*.yaml) to SVG beside it"
DESCRIPTION = (
    "Builds the Diagram of every scenario file (YAML) in the folder and writes NAME.svg next to "
    "it: systems as boxes, named ports and their connections. Needs Graphviz's `dot` (Debian "
    "package graphviz)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from iras_drake.scenario import scenarios_dir

    p.add_argument("folder", nargs="?", type=Path, default=scenarios_dir(),
                   help="folder of scenario YAML files (default: %(default)s)")
    p.add_argument("--depth", type=int, default=1, help="subsystem depth to expand (default: 1)")


def render_svg(diagram, path: Path, depth: int = 1) -> Path:
    """Write the Graphviz rendering of ``diagram`` to ``path`` (SVG)."""
    import shutil

    import pydot

    if shutil.which("dot") is None:
        raise ConfigError("Graphviz `dot` not found: install it (apt-get install graphviz)")
    graph = pydot.graph_from_dot_data(diagram.GetGraphvizString(max_depth=depth))[0]
    path.write_bytes(graph.create_svg())
    return path


def run(args: argparse.Namespace) -> int:
    from iras_drake.diagram import build_diagram
    from iras_drake.errors import ConfigError
    from iras_drake.scenario import load_scenario

    files = sorted(args.folder.glob("*.yaml"))
    if not files:
        raise ConfigError(f"folder = {str(args.folder)!r}: no scenario files (*.yaml)")
    for i, f in enumerate(files, 1):
        print(f"[{i}/{len(files)}] {f.name}", file=sys.stderr, flush=True)
        built = build_diagram(load_scenario(f))
        nested = built.diagram is not built.core  # the core inside the root with its input source
        out = render_svg(built.diagram, f.with_suffix(".svg"), args.depth + int(nested))
        print(out)
    return 0
