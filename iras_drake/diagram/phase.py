"""The phase switch of the training Diagram: which controller drives the plant, whether the cue is
on, what the trainee's hand intends (6.1.2: familiarisation, guided, practice, test)."""

from __future__ import annotations

from dataclasses import dataclass, field

from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import PortSwitch

from iras_drake.systems.phase_selector import PhaseSelector

#: Per phase: which controller drives the plant, whether cues are on, what the hand intends.
PHASE_ROUTES = {
    "familiarisation": ("passive", "none", "plan"),
    "guided": ("active", "none", "reference"),
    "practice": ("passive", "cue", "plan"),
    "test": ("passive", "none", "plan"),
}


@dataclass
class SwitchHandles:
    """A PortSwitch's ``output``, its ``selector`` and the input index of each named choice."""

    output: OutputPort
    selector: PhaseSelector
    index: dict[str, int]


def add_switch(builder: DiagramBuilder, name: str, size: int, inputs: dict[str, OutputPort]) -> SwitchHandles:
    """A C++ PortSwitch over ``inputs`` (name -> output port), starting on the first of them."""
    sw = builder.AddNamedSystem(name, PortSwitch(size))
    index = {}
    for k, port in inputs.items():
        inp = sw.DeclareInputPort(k)
        builder.Connect(port, inp)
        index[k] = int(inp.get_index())
    sel = builder.AddNamedSystem(f"{name}_selector", PhaseSelector(next(iter(index.values()))))
    builder.Connect(sel.get_output_port(), sw.get_port_selector_input_port())
    return SwitchHandles(sw.get_output_port(), sel, index)


@dataclass
class PhaseHandles:
    """The three switches (in :data:`PHASE_ROUTES` order: controller, haptic output, intent) and
    the gated systems of each branch (``active``, ``passive``, ``cue``), which hold while their
    branch is not selected."""

    switches: tuple[SwitchHandles, SwitchHandles, SwitchHandles]
    gates: dict[str, tuple] = field(default_factory=dict)


def set_phase(phases: PhaseHandles, context, phase: str) -> None:
    """Route ``context`` (the Diagram's root context) to ``phase``."""
    if phase not in PHASE_ROUTES:
        raise ValueError(f"phase = {phase!r}: must be one of {list(PHASE_ROUTES)}")
    route = PHASE_ROUTES[phase]
    for sw, choice in zip(phases.switches, route, strict=True):
        sw.selector.select(sw.selector.GetMyMutableContextFromRoot(context), sw.index[choice])
    on = {"active": route[0] == "active", "passive": route[0] == "passive", "cue": route[1] == "cue"}
    for branch, systems in phases.gates.items():
        for system in systems:  # the branch the switch does not select holds instead of computing
            system.set_enabled(system.GetMyMutableContextFromRoot(context), on[branch])
