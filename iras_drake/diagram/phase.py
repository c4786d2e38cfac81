"""The phase switch of the training Diagram: which controller drives the plant, whether the cue is
on, what the trainee's hand intends (6.1.2: familiarisation, guided, practice, test).

The phase is the training Diagram's exported input ``phase`` (1: the index of the phase in
:data:`PHASES`), so it is one value in the Context: the switches' selectors and the gates of the
idle branches are computed from it (and cached: computed once per run, not per step).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import PassThrough, PortSwitch

from iras_drake.errors import ConfigError
from iras_drake.systems.phase_selector import PhaseFlag, PhaseSelector

#: Per phase: which controller drives the plant, whether cues are on, what the hand intends.
PHASE_ROUTES = {
    "familiarisation": ("passive", "none", "plan"),
    "guided": ("active", "none", "reference"),
    "practice": ("passive", "cue", "plan"),
    "test": ("passive", "none", "plan"),
}
#: The phases in the order of the ``phase`` input's values (0, 1, 2, 3).
PHASES = tuple(PHASE_ROUTES)


def phase_index(phase: str) -> int:
    """The value of the ``phase`` input for ``phase`` (one of :data:`PHASES`)."""
    if phase not in PHASE_ROUTES:
        raise ConfigError(f"must be one of {list(PHASES)}", field="phase", value=phase)
    return PHASES.index(phase)


@dataclass
class SwitchHandles:
    """A PortSwitch's ``output``, its ``selector`` input and the input index of each named choice."""

    output: OutputPort
    selector: InputPort
    index: dict[str, int]


def add_switch(builder: DiagramBuilder, name: str, size: int, inputs: dict[str, OutputPort]) -> SwitchHandles:
    """A C++ PortSwitch over ``inputs`` (name -> output port); :func:`add_phase` drives its selector."""
    sw = builder.AddNamedSystem(name, PortSwitch(size))
    index = {}
    for k, port in inputs.items():
        inp = sw.DeclareInputPort(k)
        builder.Connect(port, inp)
        index[k] = int(inp.get_index())
    return SwitchHandles(sw.get_output_port(), sw.get_port_selector_input_port(), index)


@dataclass
class PhaseHandles:
    """The ``phase`` input to export (1), the three switches (in :data:`PHASE_ROUTES` order:
    controller, haptic output, intent) and the gated systems of each branch (``active``,
    ``passive``, ``cue``), which hold while their branch is not selected."""

    phase: InputPort
    switches: tuple[SwitchHandles, SwitchHandles, SwitchHandles]
    gates: dict[str, tuple] = field(default_factory=dict)


def add_phase(builder: DiagramBuilder, switches: tuple[SwitchHandles, SwitchHandles, SwitchHandles],
              gates: dict[str, tuple]) -> PhaseHandles:
    """Route ``switches`` and the gated systems of ``gates`` (branch -> systems with an ``enabled``
    input, see :func:`iras_drake.systems.gating.gated`) by one ``phase`` value."""
    phase = builder.AddNamedSystem("phase", PassThrough(1))
    for k, sw in enumerate(switches):
        sel = builder.AddNamedSystem(f"{sw.output.get_system().get_name()}_selector", PhaseSelector(
            [sw.index[PHASE_ROUTES[ph][k]] for ph in PHASES]))
        builder.Connect(phase.get_output_port(), sel.get_input_port())
        builder.Connect(sel.get_output_port(), sw.selector)
    on = {"active": [i for i, ph in enumerate(PHASES) if PHASE_ROUTES[ph][0] == "active"],
          "passive": [i for i, ph in enumerate(PHASES) if PHASE_ROUTES[ph][0] == "passive"],
          "cue": [i for i, ph in enumerate(PHASES) if PHASE_ROUTES[ph][1] == "cue"]}
    for branch, systems in gates.items():
        flag = builder.AddNamedSystem(f"{branch}_enabled", PhaseFlag(on[branch]))
        builder.Connect(phase.get_output_port(), flag.get_input_port())
        for system in systems:  # the branch the switch does not select holds instead of computing
            builder.Connect(flag.get_output_port(), system.GetInputPort("enabled"))
    return PhaseHandles(phase.get_input_port(), switches, gates)
