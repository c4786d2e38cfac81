"""The 3.4.1 loop is built of the systems its scenario names (each its own LeafSystem, no fused
shortcut), and the multi-rate loop (plant, friction, encoders and the inner PD at 20 kHz, the
computed-torque model terms at 1 kHz) tracks as well as the 1 kHz loop."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from iras_drake.config import load_yaml
from iras_drake.diagram import build_diagram
from iras_drake.scenario import Scenario, scenarios_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def _links(diagram) -> set[tuple[str, str, str, str]]:
    """(system, input, source system, output) for every connection."""
    return {(s.get_name(), s.get_input_port(i).get_name(), src.get_name(), src.get_output_port(o).get_name())
            for (s, i), (src, o) in diagram.connection_map().items()}


@pytest.fixture(scope="module")
def guidance():
    sc = load_yaml(Scenario, scenarios_dir() / "complete_guidance.yaml")
    return sc, build_diagram(sc)


def test_3_4_1_loop_runs_the_systems_its_scenario_names(guidance):
    from iras_drake.systems.computed_torque import ComputedTorqueController
    from iras_drake.systems.encoder import Encoders
    from iras_drake.systems.force_sensor import ForceSensors
    from iras_drake.systems.hand import SimulatedHand
    from iras_drake.systems.stribeck_friction import StribeckFriction
    from iras_drake.systems.supervisor import SafetySupervisor

    sc, built = guidance
    d = built.diagram
    ours = {s.get_name(): type(s) for s in d.GetSystems() if type(s).__module__.startswith("iras_drake")}
    # one LeafSystem per component the scenario names, nothing fused, nothing else in Python
    assert ours == {"friction": StribeckFriction, "encoders": Encoders, "force_sensors": ForceSensors,
                    "hand": SimulatedHand, "controller": ComputedTorqueController,
                    "supervisor": SafetySupervisor}
    assert sc.plant.friction.enabled and sc.hand.mode == "lagging"
    ctrl = d.GetSubsystemByName("controller")
    assert ctrl.config == sc.controller
    period = ctrl.GetUniquePeriodicDiscreteUpdateAttribute().period_sec()
    assert period == pytest.approx(1.0 / sc.controller.rate_hz)
    assert built.plant.time_step() == pytest.approx(sc.plant.time_step_s)
    assert built.plant.has_sampled_output_ports()  # no extra step of delay for the 1 kHz controller
    assert type(d.GetSubsystemByName("reference")).__name__ == "TrajectorySource"
    links = _links(d)
    for link in [("encoders", "state", "trainer_state_order", "y0"),
                 ("friction", "state", "trainer_state_order", "y0"),
                 ("hand", "state", "trainer_state_order", "y0"),
                 ("controller", "measured_state", "encoders", "measured_state"),
                 ("controller", "desired_state", "reference_split", "y0"),
                 ("controller", "desired_acceleration", "reference_split", "y1"),
                 ("supervisor", "actuation_command", "controller", "actuation"),
                 ("supervisor", "measured_state", "encoders", "measured_state"),
                 ("trainer_plant", "actuation", "supervisor", "actuation"),
                 ("force_sensors", "wrench", "hand", "hand_wrench")]:
        assert link in links, link


def _multirate():
    from speed import multirate_scenario

    return multirate_scenario()


def test_multirate_loop_composes_the_inner_pd_at_the_plant_rate():
    sc = _multirate()
    sc.hand.mode = "none"
    built = build_diagram(sc)
    d = built.diagram
    assert built.plant.time_step() == pytest.approx(5e-5)
    # live plant outputs at 20 kHz (the 1 kHz parts then read a state 50 us older), sampled at 1 kHz
    assert not built.plant.has_sampled_output_ports()
    ctrl = d.GetSubsystemByName("controller")
    assert ctrl.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == pytest.approx(1e-3)
    links = _links(d)
    assert ("inner_pd", "u0", "inner_pd_input", "y0") in links
    assert ("inner_pd_input", "u1", "encoders", "measured_state") in links
    assert ("inner_sum", "u0", "supervisor", "actuation") in links
    assert ("trainer_plant", "actuation", "inner_saturation", "y0") in links
    # the inner loop's own systems are Drake's C++ primitives (the flag selector runs at 1 kHz)
    inner = [s for s in d.GetSystems() if s.get_name().startswith("inner_")]
    cpp = {type(s).__module__ for s in inner if s.get_name() != "inner_pd_enable"}
    assert cpp == {"pydrake.systems.primitives"}
    with pytest.raises(ValueError, match="inner_pd"):
        bad = load_yaml(Scenario, scenarios_dir() / "training_session.yaml")
        bad.controller.inner_pd = True
        build_diagram(bad)


def test_multirate_loop_tracks_as_well_as_the_1khz_loop():
    """Tip error over the first 3 s of the built-in trajectory (start ramp and the first motion),
    controller model mismatched, no user: the 20 kHz loop within 10 % of the 1 kHz one."""
    import tracking

    from iras_drake.experiments.guidance import run_guidance

    errs = {}
    for label, sc in (("1khz", tracking.mismatched()), ("20khz", _multirate())):
        sc.hand.mode = "none"
        errs[label] = run_guidance(build_diagram(sc), 3.0).errors.tip_max_mm()
    for arm in ("left", "right"):
        assert np.isfinite(errs["20khz"][arm]) and errs["20khz"][arm] > 0
        assert errs["20khz"][arm] <= 1.1 * errs["1khz"][arm], errs
