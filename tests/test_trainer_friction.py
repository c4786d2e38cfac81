"""The friction law (eq 3.16-3.17) against hand-computed values, and the plant's compiled copy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iras_drake.trainer.friction import (
    PITCH_THESIS,
    YAW_THESIS,
    JointFriction,
    stribeck_force,
    stribeck_force_eq316,
)


def eq317_by_hand(v, f, p):
    fs = p.a2 * f * f + p.a1 * f + p.a0
    return (p.mu_e * f + (fs - p.mu_e * f) * math.exp(-((v / p.v_s) ** 2))) * math.copysign(1.0, v)


@pytest.mark.parametrize("p", [PITCH_THESIS, YAW_THESIS])
def test_eq317_values(p):
    # pitch at the Stribeck velocity with a 3 N output: 0.24 + 2.157 / e = 1.0335 N
    if p is PITCH_THESIS:
        assert stribeck_force(0.02, 3.0, p.mu_e, p.a2, p.a1, p.a0, p.v_s) == pytest.approx(
            0.24 + (-0.288 + 1.209 + 1.476 - 0.24) / math.e, abs=1e-12)
    for v in (-0.1, -0.01, 0.001, 0.02, 0.125):
        for f in (1.0, 4.0, 7.0):
            assert stribeck_force(v, f, p.mu_e, p.a2, p.a1, p.a0, p.v_s) == pytest.approx(
                eq317_by_hand(v, f, p), abs=1e-12)
    # at high speed eq 3.17 tends to the Coulomb part mu_e f_des
    assert stribeck_force(1.0, 5.0, p.mu_e, p.a2, p.a1, p.a0, p.v_s) == pytest.approx(p.mu_e * 5.0, rel=1e-9)


def test_eq316_is_eq317_with_constant_forces():
    p = PITCH_THESIS
    f = 2.0
    fc, fs = p.mu_e * f, p.a2 * f * f + p.a1 * f + p.a0
    v = np.linspace(-0.1, 0.1, 41)
    np.testing.assert_allclose(stribeck_force_eq316(v, fc, fs, p.v_s),
                               stribeck_force(v, f, p.mu_e, p.a2, p.a1, p.a0, p.v_s), atol=1e-12)


def test_joint_friction_opposes_motion_in_joint_units():
    law = JointFriction()
    v = np.array([0.5, -0.5, 1.0, 0.05, 0.3] * 2)  # rad/s, m/s
    tau = law.torque(v, np.full(10, 3.0))
    assert np.all(np.sign(tau) == -np.sign(v))
    # pitch: torque = eq 3.17 force at the arc radius x radius, at contact speed v r
    r = PITCH_THESIS.radius_m
    assert -tau[0] == pytest.approx(eq317_by_hand(0.5 * r, 3.0, PITCH_THESIS) * r, rel=1e-12)


def test_friction_system_equals_law():
    from pydrake.systems.framework import DiagramBuilder

    from iras_drake.systems.stribeck_friction import StribeckFriction

    law = JointFriction()
    law.bands = np.full(10, 2e-3)
    builder = DiagramBuilder()
    sys_ = builder.AddSystem(StribeckFriction(law))
    builder.ExportInput(sys_.GetInputPort("state"), "state")
    builder.ExportInput(sys_.GetInputPort("haptic_force_desired"), "f")
    builder.ExportOutput(sys_.GetOutputPort("friction_force"), "out")
    d = builder.Build()
    ctx = d.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.normal(0, 0.3, 20)
        f = rng.uniform(-7, 7, 10)
        d.get_input_port(0).FixValue(ctx, x)
        d.get_input_port(1).FixValue(ctx, f)
        np.testing.assert_allclose(d.get_output_port(0).Eval(ctx), law.torque(x[10:], f), atol=1e-12)
