"""The tool library of the virtual cholecystectomy (thesis 5.3.1, Fig 5-4), pure data.

Each instrument has a tip geometry (the contact sphere at the kinematic tip of eq 3.1 and its jaw
length) and a handle action: what closing or opening the handle (the grasp joint q5, the handle
opening angle from closed, rad) does at the tip.

=================  ========  ==================================================================
tool               action    what the handle does
=================  ========  ==================================================================
grasping_forceps   grasp     closing below ``grasp_close_rad`` on tissue holds it; opening past
                             ``release_open_rad`` lets go (left port, holds the Hartmann's pouch)
hook_electrode     cautery   nothing (no jaws); the footswitch energises the hook
curved_forceps     grasp     as the grasper (used to inspect behind the duct)
clip_applicator    clip      squeezing the handle shut from open deploys one clip at the tip
scissors           cut       closing the blades from open over the duct divides it
=================  ========  ==================================================================

The jaw opening angle is ``jaw_ratio`` times the handle angle. The left port always holds the
grasping forceps; the right port changes tool between subtasks (``tool_id`` per arm indexes
:data:`iras_drake.data.trial.TOOLS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from iras_drake.data.trial import TOOLS

Action = Literal["grasp", "cautery", "clip", "cut"]


@dataclass(frozen=True)
class Tool:
    """One instrument: name, handle action and tip geometry (m, rad)."""

    name: str
    action: Action
    tip_radius_m: float
    jaw_length_m: float
    jaw_ratio: float
    sharp: bool
    description: str

    @property
    def index(self) -> int:
        """Index into :data:`TOOLS` (the ``tool_id`` value)."""
        return TOOLS.index(self.name)

    def jaw_angle(self, handle_angle_rad: float) -> float:
        """Jaw opening (rad) for a handle opening angle (rad); 0 for the jawless hook."""
        return self.jaw_ratio * handle_angle_rad


LIBRARY: dict[str, Tool] = {
    t.name: t
    for t in (
        Tool("grasping_forceps", "grasp", 0.0025, 0.018, 1.0, False,
             "5 mm atraumatic grasper, fenestrated straight jaws"),
        Tool("hook_electrode", "cautery", 0.0010, 0.006, 0.0, False,
             "L-hook monopolar electrode; no jaws, energised by the footswitch"),
        Tool("curved_forceps", "grasp", 0.0020, 0.016, 1.0, False,
             "Maryland-type curved dissector, curved jaws for passing behind the duct"),
        Tool("clip_applicator", "clip", 0.0025, 0.010, 0.5, False,
             "10 mm clip applier; one clip per handle squeeze"),
        Tool("scissors", "cut", 0.0015, 0.015, 1.0, True,
             "Metzenbaum-type curved scissors"),
    )
}
assert tuple(LIBRARY) == TOOLS


def tool_by_name(name: str) -> Tool:
    """The tool called ``name``; a clear error naming it and the known tools otherwise."""
    try:
        return LIBRARY[name]
    except KeyError:
        raise KeyError(f"tool {name!r} is not in the tool library; known: {list(TOOLS)}") from None


def tool_by_id(tool_id: int) -> Tool:
    """The tool with index ``tool_id`` into :data:`TOOLS`; a clear error for a bad index."""
    i = int(tool_id)
    if not 0 <= i < len(TOOLS):
        raise ValueError(f"tool_id = {tool_id!r}: must be 0..{len(TOOLS) - 1} ({list(TOOLS)})")
    return LIBRARY[TOOLS[i]]
