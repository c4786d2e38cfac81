"""The per-step laws rewritten for speed give bit for bit what their plain forms give: the
supervisor's soft walls written into scratch vectors, and the whole-array tests through
``count_nonzero``."""

from __future__ import annotations

import numpy as np

from iras_drake.control.supervisor import SupervisorLaw, soft_wall
from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER
from iras_drake.fastcheck import all_finite, every, some


def _same_bits(a, b) -> bool:
    return np.array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64))  # signed zeros too


def test_the_fast_paths_soft_wall_is_soft_wall_bit_for_bit():
    law = SupervisorLaw(mode="active")
    rng = np.random.default_rng(5)
    lo, hi = np.asarray(JOINT_LOWER, float), np.asarray(JOINT_UPPER, float)
    hits = 0
    for _ in range(3000):
        # near the limits, so the walls act (inside the width, at the edge, beyond)
        edge = np.where(rng.random(10) < 0.5, lo, hi)
        q = edge + rng.normal(0.0, 2.0, 10) * law.wall_width
        v = rng.normal(0.0, 0.5, 10) * rng.choice([0.0, 1.0], 10)
        want = soft_wall(q, v, law.lower, law.upper, law.wall_width, law.wall_k, law.wall_c)
        got = law._wall_into(q, v).copy()
        assert _same_bits(got, want)
        # both are the wall law written out plainly (k p - c v into the wall), bit for bit
        lo_pen = np.maximum(law.lower + law.wall_width - q, 0.0)
        hi_pen = np.maximum(q - (law.upper - law.wall_width), 0.0)
        plain = law.wall_k * (lo_pen - hi_pen)
        plain = plain - law.wall_c * np.where(lo_pen > 0, np.minimum(v, 0.0), 0.0)
        plain = plain - law.wall_c * np.where(hi_pen > 0, np.maximum(v, 0.0), 0.0)
        assert _same_bits(want, plain)
        hits += int(np.count_nonzero(want))
    assert hits > 1000  # the walls did act


def test_the_count_nonzero_tests_are_all_and_any():
    rng = np.random.default_rng(2)
    for _ in range(500):
        x = rng.choice([0.0, 1.0, -0.0, np.nan, np.inf, -np.inf, 2.5], rng.integers(0, 12))
        assert all_finite(x) == bool(np.isfinite(x).all())
        assert some(x) == bool(x.any())
        assert every(x) == bool(x.all())
        b = x > 0.5
        assert some(b) == bool(b.any()) and every(b) == bool(b.all())


def test_friction_wired_to_zero_skips_its_force_input_with_the_same_torque():
    from iras_drake.diagram import build_diagram
    from iras_drake.scenario import Scenario
    from iras_drake.systems.stribeck_friction import StribeckFriction

    sc = Scenario(name="friction_zero_wiring")
    sc.hand.mode = "none"
    built = build_diagram(sc)
    wired = built.diagram.GetSubsystemByName("friction")
    assert wired._fdes_zero  # the 3.4.1 loop renders no haptic force: its f_des is the zero source
    plain = StribeckFriction(wired.law)
    rng = np.random.default_rng(4)
    for _ in range(50):
        x = np.concatenate([rng.uniform(-0.5, 0.5, 10), rng.normal(0.0, 0.05, 10)])
        outs = []
        for system in (wired, plain):
            c = system.CreateDefaultContext()
            system.GetInputPort("state").FixValue(c, x)
            system.GetInputPort("haptic_force_desired").FixValue(c, np.zeros(10))
            outs.append(system.get_output_port().Eval(c).copy())
        assert _same_bits(outs[0], outs[1]) and np.count_nonzero(outs[0]) > 0
        assert _same_bits(outs[0], wired.law.torque(x[10:], np.zeros(10)))
