"""The per-step laws rewritten for speed give bit for bit what their plain forms give: the
supervisor's soft walls as its compiled fast path computes them, the whole-array tests through
``count_nonzero``, and the compiled kernels (``iras_drake/jit.py``) of the computed-torque
controller, the friction of eq 3.17 and the sensors' rounding, signed zeros, NaN and inf included;
and the one kernel that stands for Drake's arithmetic, the trainer's gravity and mass-matrix
diagonal, within rounding of Drake's."""

from __future__ import annotations

import numpy as np
from numba import njit

from iras_drake.control.supervisor import SupervisorLaw, _wall_at, soft_wall
from iras_drake.conventions import JOINT_LOWER, JOINT_UPPER
from iras_drake.fastcheck import all_finite, every, some


def _same_bits(a, b) -> bool:
    return np.array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64))  # signed zeros too


@njit
def _walls_into(q, v, lim, out):
    for i in range(q.shape[0]):
        out[i] = _wall_at(i, q, v, lim)


def _walls(q, v, lim) -> np.ndarray:
    """The supervisor fast path's soft walls (:func:`_wall_at`) of every joint."""
    out = np.empty(q.shape[0])
    _walls_into(q, v, lim, out)
    return out


def _pid_plain(err, integral, a_d, kpd, ki) -> np.ndarray:
    """u of eq 3.9 as the controller's numpy form computed it: ``(e Kpd)[:n] + (e Kpd)[n:]``, plus
    the reference, plus the integral term, each an in-place ufunc."""
    n = integral.shape[0]
    scratch = np.multiply(err, kpd)
    out = np.add(scratch[:n], scratch[n:])
    np.add(out, a_d, out=out)
    return np.add(out, np.multiply(integral, ki), out=out)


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
        got = _walls(q, v, law._limits)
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


_SPECIAL = np.array([0.0, -0.0, 1.0, -1.0, 1e-300, 3.0, np.nan, np.inf, -np.inf])


def _vec(rng, n, special=0.1, scale=1.0):
    """A random vector with some signed zeros, NaN and infinities mixed in."""
    x = rng.normal(0.0, scale, n)
    k = rng.random(n) < special
    x[k] = rng.choice(_SPECIAL, int(k.sum()))
    return x


def test_the_compiled_pid_and_model_terms_are_the_numpy_forms_bit_for_bit():
    """The computed-torque controller's two kernels against the numpy forms they replace: the
    error, the clamped integral, u (:func:`_pid_plain`, the controller's former numpy form) and
    its finiteness test (``math.isfinite(np.add.reduce(u))``), the plant-order copies; then
    D u + C v + g + b v
    permuted, minus friction, clamped, and the gravity hold."""
    import math

    from iras_drake.control.computed_torque import model_terms_kernel, pid_step_kernel

    rng = np.random.default_rng(11)
    n = 10
    perm = rng.permutation(n)
    to_plant_x = np.concatenate([perm, perm + n])
    to_project = np.argsort(perm)
    kpd, ki = np.abs(rng.normal(50, 20, 2 * n)), np.abs(rng.normal(5, 2, n))
    limits = np.abs(rng.normal(3, 1, n))
    held = 0
    for trial in range(3000):
        special = 0.0 if trial % 3 else 0.05
        xd, xm, ad, prev = _vec(rng, 2 * n, special), _vec(rng, 2 * n, special), _vec(rng, n, special), \
            _vec(rng, n, special, 0.01)
        err, integral, u, xp, up = (np.empty(k) for k in (2 * n, n, n, 2 * n, n))
        ok = pid_step_kernel(xd, xm, ad, prev, kpd, ki, 1e-3, 0.01, to_plant_x, err, integral, u, xp, up)
        with np.errstate(all="ignore"):
            e = xd - xm
            i2 = np.maximum(np.minimum(e[:n] * 1e-3 + prev, 0.01), -0.01)
            u2 = _pid_plain(e, i2, ad, kpd, ki)
            ok2 = math.isfinite(np.add.reduce(u2))
        assert ok == ok2 and _same_bits(err, e) and _same_bits(integral, i2) and _same_bits(u, u2)
        held += not ok
        if not ok:
            continue
        assert _same_bits(xp, xm[to_plant_x]) and _same_bits(up, u2[perm])
        inv, gf, damp, fric = _vec(rng, n, special), _vec(rng, n, special), np.abs(rng.normal(0, 1, n)), \
            _vec(rng, n, special)
        tau, act, grav = np.empty(n), np.empty(n), np.empty(n)
        model_terms_kernel(inv, gf, damp, xp, to_project, fric, limits, -limits, tau, act, grav)
        with np.errstate(all="ignore"):
            t2 = np.subtract(inv, gf)
            t2 = np.add(t2, np.multiply(damp, xp[n:]))
            a2 = np.maximum(np.minimum(t2[to_project] - fric, limits), -limits)
        assert _same_bits(tau, t2) and _same_bits(act, a2) and _same_bits(grav, np.negative(gf[to_project]))
    assert 50 < held < 1500  # both ways taken


def test_the_compiled_friction_and_quantisation_are_the_numpy_forms_bit_for_bit():
    """Eq 3.17's allocation-free form (two kernels around numpy's exp) against the eight-ufunc
    numpy form it replaces, short and long (haptic output) forms; the sensors' rounding against
    :func:`quantise`."""
    from iras_drake.trainer.friction import JointFriction
    from iras_drake.trainer.sensors import WRENCH_RESOLUTION, quantise, quantise_into

    law = JointFriction()
    rng = np.random.default_rng(12)
    for trial in range(3000):
        special = 0.0 if trial % 3 else 0.05
        v = _vec(rng, 10, special, 0.05)
        f = None if trial % 2 else np.where(rng.random(10) < 0.7, _vec(rng, 10, special), 0.0)
        got = law.torque_into(v, f, np.empty(10))
        with np.errstate(all="ignore"):
            sign = np.maximum(np.minimum(v * law._r_over_band, 1.0), -1.0)
            decay = np.exp(v * v * law._neg_r2_over_vs2)
            if f is None or not np.count_nonzero(f):
                decay = decay * law._neg_a0_r
            else:
                fa = np.abs(f)
                decay = decay * ((fa * law.a2 + law._a1_minus_mu) * fa + law.a0)
                decay = (decay + fa * law.mu_e) * law._neg_r
            want = sign * decay
        assert _same_bits(got, want), trial
        w, noise = _vec(rng, 12, special, 2.0), rng.normal(0, 0.01, 12)
        out = np.empty(12)
        quantise_into(w, noise, WRENCH_RESOLUTION, out)
        with np.errstate(all="ignore"):
            assert _same_bits(out, quantise(w + noise, WRENCH_RESOLUTION))
        x = _vec(rng, 20, special)
        res = np.full(10, 1e-4)
        quantise_into(x, np.zeros(0), res, out := np.empty(20))
        with np.errstate(all="ignore"):
            assert _same_bits(out[:10], quantise(x[:10], res)) and _same_bits(out[10:], x[10:])


def _same_values(a, b) -> bool:
    """Bit for bit, except that any NaN equals any NaN (its sign and payload carry nothing)."""
    a, b = np.asarray(a), np.asarray(b)
    nan = np.isnan(a)
    return bool(np.array_equal(nan, np.isnan(b)) and _same_bits(a[~nan], b[~nan]))


def _hand_forces_plain(cfg, q, v, target_q=None):
    """The hand's law in Python floats, as it was written before it was compiled (with the sine
    and cosine of an infinity NaN, as in C, where Python's ``math`` raises)."""
    import math

    def sin(x):
        return math.sin(x) if not math.isinf(x) else math.nan

    def cos(x):
        return math.cos(x) if not math.isinf(x) else math.nan

    q, v = [float(x) for x in q], [float(x) for x in v]
    tq = None if target_q is None else [float(x) for x in target_q]
    off, k, d = cfg.handle_offset_m, cfg.stiffness, cfg.damping
    tau, wrench = [0.0] * 10, [0.0] * 12
    for a in (0, 5):
        s1, c1, s2, c2 = sin(q[a]), cos(q[a]), sin(q[a + 1]), cos(q[a + 1])
        z0, z1, z2 = c1 * s2, -s1, c1 * c2
        d10, d11, d12 = -s1 * s2, -c1, -s1 * c2
        d20, d21, d22 = c1 * c2, 0.0, -c1 * s2
        s = q[a + 3] - off
        v1, v2, v4 = v[a], v[a + 1], v[a + 3]
        f0 = -d * (s * (d10 * v1 + d20 * v2) + z0 * v4)
        f1 = -d * (s * (d11 * v1 + d21 * v2) + z1 * v4)
        f2 = -d * (s * (d12 * v1 + d22 * v2) + z2 * v4)
        t_roll, t_grasp = -cfg.roll_damping * v[a + 2], -cfg.grasp_damping * v[a + 4]
        if tq is not None:
            ts1, tc1, ts2, tc2 = sin(tq[a]), cos(tq[a]), sin(tq[a + 1]), cos(tq[a + 1])
            st = tq[a + 3] - off
            f0 += k * (st * (tc1 * ts2) - s * z0)
            f1 += k * (st * -ts1 - s * z1)
            f2 += k * (st * (tc1 * tc2) - s * z2)
            t_roll += cfg.roll_stiffness * (tq[a + 2] - q[a + 2])
            t_grasp += cfg.grasp_stiffness * (tq[a + 4] - q[a + 4])
        tau[a:a + 5] = [s * (d10 * f0 + d11 * f1 + d12 * f2), s * (d20 * f0 + d22 * f2), t_roll,
                        z0 * f0 + z1 * f1 + z2 * f2, t_grasp]
        w = 6 * (a // 5)
        wrench[w:w + 6] = [f0, -f1, -f2, z0 * t_roll, -z1 * t_roll, -z2 * t_roll]
    return np.array(tau), np.array(wrench)


def test_the_compiled_hand_law_is_its_float_form_bit_for_bit():
    from iras_drake.operator.hand import HandConfig, hand_forces

    rng = np.random.default_rng(13)
    cfg = HandConfig(mode="intent", stiffness=400.0, damping=8.0, roll_stiffness=0.2, grasp_stiffness=1.0)
    with np.errstate(all="ignore"):
        for trial in range(5000):
            special = 0.0 if trial % 3 else 0.05
            q, v, t = _vec(rng, 10, special), _vec(rng, 10, special), _vec(rng, 10, special)
            for target in (None, t):
                got, want = hand_forces(cfg, q, v, target), _hand_forces_plain(cfg, q, v, target)
                assert _same_values(got[0], want[0]) and _same_values(got[1], want[1]), trial


def _drake_terms(plant, perm, q):
    """Drake's gravity hold and mass-matrix diagonal at ``q`` (project order)."""
    ctx = plant.CreateDefaultContext()
    idx, to_plant = np.argmax(perm, axis=1), np.argmax(perm, axis=0)
    plant.SetPositions(ctx, q[to_plant])
    return -plant.CalcGravityGeneralizedForces(ctx)[idx], plant.CalcMassMatrix(ctx).diagonal()[idx]


def _tilted_urdf(tmp_path):
    """The shipped URDF with every joint moved and turned off its link's origin, an off-axis
    joint axis, off-diagonal inertias and a body welded to the instrument: a chain that exercises
    every term of the compiled pass."""
    import re

    from iras_drake.conventions import default_urdf

    text = default_urdf().read_text()
    k = iter(range(100))

    def joint_origin(m):
        i = next(k)
        return (f'<origin xyz="{0.01 * (i % 3)} {-0.02 + 0.01 * (i % 5)} {0.015 * (i % 2)}" '
                f'rpy="{0.1 * i} {-0.2 + 0.05 * i} {0.3}"/><axis xyz="{1 + i % 2} 0.3 {0.5 * (i % 3)}"/>')

    text = re.sub(r'<origin xyz="0 0 0"/><axis xyz="[^"]*"/>', joint_origin, text)
    text = text.replace('ixy="0" ixz="0"', 'ixy="2e-6" ixz="-3e-6"')
    text = text.replace('<origin xyz="0 0 0"/><mass', '<origin xyz="0.01 -0.02 0.03" rpy="0.2 0.1 0"/><mass')
    weld = ('<link name="left_camera"><inertial><origin xyz="0.01 0 -0.02"/><mass value="0.05"/>'
            '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="3e-5"/></inertial></link>'
            '<joint name="left_camera_mount" type="fixed"><parent link="left_instrument"/>'
            '<child link="left_camera"/><origin xyz="0.02 0.01 -0.3" rpy="0.5 0 0.2"/></joint></robot>')
    path = tmp_path / "tilted.urdf"
    path.write_text(text.replace("</robot>", weld))
    return path


def test_the_compiled_gravity_and_inertia_are_drakes_within_rounding(tmp_path):
    """The force chain's model terms from one compiled pass (:mod:`iras_drake.trainer.dynamics`)
    equal Drake's ``CalcGravityGeneralizedForces`` and ``CalcMassMatrix`` diagonal within 1e-12
    (relative) over random poses: on the shipped trainer, on one whose joints are moved and
    turned off their links' origins (off-axis axes, off-diagonal inertias, a welded body) and
    without gravity; the :class:`PlantModel` the haptic systems share serves the same numbers,
    a non-finite joint read as 0 (as before)."""
    from pydrake.multibody.plant import MultibodyPlant

    from iras_drake.systems.force_controller import PlantModel
    from iras_drake.systems.trainer_plant import chain_model, joint_permutation, load_trainer_model

    rng = np.random.default_rng(5)
    for urdf, gravity in ((None, True), (_tilted_urdf(tmp_path), True), (None, False)):
        plant = MultibodyPlant(0.001)
        load_trainer_model(plant, urdf)
        if not gravity:
            plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
        plant.Finalize()
        perm = joint_permutation(plant)
        chain = chain_model(plant, perm)
        assert chain is not None and chain.n_joints == 10
        model = PlantModel(plant, perm)
        for _ in range(300):
            q = rng.uniform(-3.0, 3.0, 10)
            q[3::5] = rng.uniform(-0.05, 0.3, 2)
            g0, m0 = _drake_terms(plant, perm, q)
            g1, m1 = chain.terms(q)
            scale = max(np.abs(g0).max(), 1e-3)
            assert np.abs(g1 - g0).max() <= 1e-12 * scale
            assert np.all(np.abs(m1 - m0) <= 1e-12 * np.abs(m0)) and np.all(m0 > 0)
            assert np.array_equal(model.gravity_hold(q), g1) and np.array_equal(model.inertia(q), m1)
            if not gravity:
                assert np.all(g1 == 0.0)
        bad = q.copy()
        bad[2], bad[7] = np.nan, np.inf
        clean = np.nan_to_num(bad)
        assert np.array_equal(model.gravity_hold(bad), chain.terms(clean)[0])
        assert np.array_equal(model.mass_matrix(bad), model.mass_matrix(clean))


def test_a_plant_the_compiled_pass_does_not_model_keeps_drakes_route():
    """No chain model, so :class:`PlantModel` reads Drake's calls (and equals them), for a body on
    a joint the compiled pass does not know (a free body's floating joint), for a trainer whose
    motors have a reflected inertia (which Drake adds to the mass matrix) and for one whose model
    has gravity switched off."""
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import JointActuatorIndex, SpatialInertia

    from iras_drake.systems.force_controller import PlantModel
    from iras_drake.systems.trainer_plant import chain_model, joint_permutation, load_trainer_model

    plant = MultibodyPlant(0.0)
    plant.AddRigidBody("free", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.Finalize()
    assert chain_model(plant, np.eye(plant.num_velocities())) is None
    q = np.array([0.3, -0.2, 0.1, 0.15, 0.2, -0.1, 0.25, 0.4, 0.12, 0.1])
    for case in ("rotor", "no gravity"):
        plant = MultibodyPlant(0.001)
        load_trainer_model(plant)
        if case == "rotor":
            for i in range(plant.num_actuators()):
                plant.get_mutable_joint_actuator(JointActuatorIndex(i)).set_default_rotor_inertia(1e-4)
                plant.get_mutable_joint_actuator(JointActuatorIndex(i)).set_default_gear_ratio(10.0)
        else:
            plant.set_gravity_enabled(plant.GetModelInstanceByName("iras_trainer"), False)
        plant.Finalize()
        perm = joint_permutation(plant)
        assert chain_model(plant, perm) is None, case
        g0, m0 = _drake_terms(plant, perm, q)
        model = PlantModel(plant, perm)
        assert np.array_equal(model.gravity_hold(q), g0) and np.array_equal(model.inertia(q), m0)
        assert (case == "rotor") == bool(np.all(m0 > 0.01))  # the rotor's 1e-2 on every joint


def test_the_compiled_path_matching_is_the_numpy_form_bit_for_bit():
    """The cue's matching (:func:`nearest_on_segments_fast`, one compiled pass) against its
    readable numpy form over random paths, windows and tips: the same point, fractional index
    and so the same bits, with repeated points (zero-length segments), tips on a vertex, signed
    zeros and NaN tips (``np.argmin``'s rule) included."""
    from iras_drake.control.haptic_cue import nearest_on_segments, nearest_on_segments_fast

    rng = np.random.default_rng(17)
    nan_seen = 0
    for trial in range(3000):
        n = int(rng.integers(1, 40))
        pts = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
        if trial % 5 == 0 and n > 3:
            pts[2] = pts[1]  # a zero-length segment
        lo = int(rng.integers(0, n))
        hi = int(rng.integers(lo, n))
        p = pts[int(rng.integers(0, n))].copy() if trial % 7 == 0 else rng.normal(0, 0.05, 3)
        if trial % 11 == 0:
            p = np.array([-0.0, 0.0, -0.0])
            pts[lo] = [0.0, -0.0, 0.0]
        if trial % 13 == 0:
            p[int(rng.integers(0, 3))] = np.nan
        c0, i0 = nearest_on_segments(pts, p, lo, hi)
        c1, i1 = nearest_on_segments_fast(pts, p, lo, hi)
        nan_seen += bool(np.isnan(i0))
        assert _same_bits(c0, c1) and _same_bits(np.float64(i0), np.float64(i1)), (trial, c0, c1, i0, i1)
    assert nan_seen > 50
