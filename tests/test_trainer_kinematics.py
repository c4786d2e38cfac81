"""Kinematics (eq 3.1-3.3) against MultibodyPlant, and IK(FK(q)) = q over the workspace."""

from __future__ import annotations

import numpy as np

from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER
from iras_drake.trainer import kinematics as kin


def random_q(rng, n):
    return rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(n, 10))


def test_forward_kinematics_matches_plant_frames(model):
    plant, ctx, perm = model
    rng = np.random.default_rng(1)
    for q in random_q(rng, 25):
        plant.SetPositions(ctx, perm.T @ q)
        for a, arm in enumerate(("left", "right")):
            x_te = plant.CalcRelativeTransform(
                ctx, plant.GetFrameByName(f"{arm}_trocar"), plant.GetFrameByName(f"{arm}_instrument"))
            t = kin.forward_kinematics(q[5 * a : 5 * a + 5])
            np.testing.assert_allclose(t, x_te.GetAsMatrix4(), atol=1e-9)
            tip = plant.GetFrameByName(f"{arm}_instrument")
            x_we = plant.CalcRelativeTransform(ctx, plant.world_frame(), tip)
            np.testing.assert_allclose(kin.tip_pose_world(q)[a], x_we.GetAsMatrix4(), atol=1e-9)


def test_jacobian_matches_plant(model):
    from pydrake.multibody.tree import JacobianWrtVariable

    plant, ctx, perm = model
    rng = np.random.default_rng(2)
    for q in random_q(rng, 25):
        plant.SetPositions(ctx, perm.T @ q)
        for a, arm in enumerate(("left", "right")):
            trocar = plant.GetFrameByName(f"{arm}_trocar")
            j = plant.CalcJacobianSpatialVelocity(
                ctx, JacobianWrtVariable.kV, plant.GetFrameByName(f"{arm}_instrument"), np.zeros(3),
                trocar, trocar)
            j_project = (j @ perm.T)[:, 5 * a : 5 * a + 4]
            np.testing.assert_allclose(kin.geometric_jacobian(q[5 * a : 5 * a + 5]), j_project, atol=1e-9)
            # eq 3.2's position rows are the linear rows of the spatial Jacobian
            np.testing.assert_allclose(kin.jacobian_eq32(q[5 * a : 5 * a + 5])[:3], j_project[3:], atol=1e-9)


def test_eq31_printed_matrix_entries():
    # eq 3.1 written out by hand at one configuration
    q1, q2, q3, q4 = 0.3, -0.5, 1.1, 0.2
    s1, c1, s2, c2, s3, c3 = np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2), np.sin(q3), np.cos(q3)
    expected = np.array([
        [s1 * s2 * s3 + c2 * c3, s1 * s2 * c3 - c2 * s3, c1 * s2, q4 * c1 * s2],
        [c1 * s3, c1 * c3, -s1, -q4 * s1],
        [s1 * c2 * s3 - s2 * c3, s1 * c2 * c3 + s2 * s3, c1 * c2, q4 * c1 * c2],
        [0, 0, 0, 1],
    ])
    np.testing.assert_allclose(kin.forward_kinematics([q1, q2, q3, q4]), expected, atol=1e-15)


def test_ik_recovers_joints_over_workspace_including_q2_near_zero():
    rng = np.random.default_rng(3)
    q = rng.uniform([-1.0, -1.0, -3.0, 0.01], [1.0, 1.0, 3.0, 0.35], size=(20000, 4))
    q[:5000, 1] = rng.uniform(-1e-9, 1e-9, 5000)  # yaw at (almost) zero: eq 3.3 divides by sin q2 there
    q[5000:6000, 1] = 0.0
    back = kin.inverse_kinematics(kin.forward_kinematics(q))
    np.testing.assert_allclose(back, q, atol=1e-9)


def test_joints_from_tip_world_round_trip():
    rng = np.random.default_rng(4)
    q = rng.uniform(JOINT_LOWER, JOINT_UPPER, size=(500, 10))
    q[:, [3, 8]] = rng.uniform(0.02, 0.35, size=(500, 2))
    p = kin.tip_position_world(q)
    for a, arm in enumerate(("left", "right")):
        back = kin.joints_from_tip_world(p[:, a], arm, roll=q[:, 5 * a + 2], grasp=q[:, 5 * a + 4])
        np.testing.assert_allclose(back, q[:, 5 * a : 5 * a + 5], atol=1e-9)
