"""The per-step systems written for speed compute what their pure laws say: the computed-torque
controller equals eq 3.9 built from the model's mass matrix and bias terms, friction equals
eq 3.17, encoders and force sensors equal their sensor models."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.control.computed_torque import ComputedTorqueConfig, computed_torque, pid_acceleration
from iras_drake.conventions import N_JOINTS, default_urdf
from iras_drake.trainer.friction import JointFriction, stribeck_force


def _fixed_step(system, inputs: dict, t: float):
    from pydrake.systems.analysis import Simulator

    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(ctx, value)
    sim.AdvanceTo(t)
    return ctx


@pytest.mark.parametrize("inner_pd", [False, True])
def test_computed_torque_system_equals_eq39(inner_pd):
    """The loop's one implementation (Drake's C++ inverse dynamics on the model) against eq 3.9
    assembled from D(q), C(q, v) v, g(q), joint damping and the friction estimate."""
    from iras_drake.systems.computed_torque import ComputedTorqueController, make_model_plant

    cfg = ComputedTorqueConfig(inertia_scale=1.1, friction_scale=0.8, inner_pd=inner_pd, ki=0.0)
    law = JointFriction(tuple(p.scaled(0.8) for p in JointFriction().axes[:5]))
    law.bands = np.full(10, 5e-4)
    ctrl = ComputedTorqueController(default_urdf(), cfg, law)
    rng = np.random.default_rng(1)
    xm = np.r_[rng.uniform(-0.3, 0.3, N_JOINTS), rng.uniform(-0.2, 0.2, N_JOINTS)]
    xm[[3, 8]] = [0.12, 0.2]
    xd = xm + rng.normal(0.0, 0.01, 2 * N_JOINTS)
    ad = rng.normal(0.0, 0.5, N_JOINTS)
    ctx = _fixed_step(ctrl, {"measured_state": xm, "desired_state": xd, "desired_acceleration": ad}, 0.0005)
    got = ctrl.GetOutputPort("actuation").Eval(ctx)

    plant, pctx, perm, limits = make_model_plant(default_urdf(), 1.1)
    plant.SetPositionsAndVelocities(pctx, np.r_[perm.T @ xm[:N_JOINTS], perm.T @ xm[N_JOINTS:]])
    D = perm @ plant.CalcMassMatrix(pctx) @ perm.T
    damping = np.array([plant.get_joint(plant.GetJointByName(n).index()).default_damping()
                        for n in _joint_names()])
    bias = perm @ plant.CalcBiasTerm(pctx) - perm @ plant.CalcGravityGeneralizedForces(pctx) \
        + damping * xm[N_JOINTS:]
    kp, kd, ki = cfg.gains()
    if inner_pd:
        kp, kd = 0.0 * kp, 0.0 * kd
    u = pid_acceleration(xm[:N_JOINTS], xm[N_JOINTS:], xd[:N_JOINTS], xd[N_JOINTS:], ad, 0.0, kp, kd, ki)
    want = np.clip(computed_torque(D, bias, u, -law.torque(xd[N_JOINTS:])), -limits, limits)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ctrl.GetOutputPort("gravity_hold").Eval(ctx),
                               -perm @ plant.CalcGravityGeneralizedForces(pctx), atol=1e-12)


def _joint_names():
    from iras_drake.conventions import JOINT_NAMES

    return JOINT_NAMES


def test_friction_in_place_equals_eq317():
    law = JointFriction()
    law.bands = np.linspace(1e-4, 2e-3, 10)
    rng = np.random.default_rng(0)
    out = np.empty(10)
    for f_des in (None, np.zeros(10), rng.normal(0.0, 3.0, 10)):
        v = rng.normal(0.0, 0.3, 10)
        v[0] = 0.0
        vr = v * law.radius
        f = 0.0 if f_des is None else f_des
        ref = -stribeck_force(vr, f, law.mu_e, law.a2, law.a1, law.a0, law.v_s,
                              sign=np.clip(vr / law.bands, -1, 1)) * law.radius
        np.testing.assert_allclose(law.torque_into(v, f_des, out), ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(law.torque(v, f_des), ref, rtol=1e-12, atol=1e-15)


def test_encoders_and_force_sensors_equal_their_models():
    from pydrake.systems.framework import DiagramBuilder

    from iras_drake.conventions import ENCODER_RESOLUTION
    from iras_drake.systems.encoder import Encoders
    from iras_drake.systems.force_sensor import ForceSensors, noise_vector
    from iras_drake.trainer.sensors import force_sensor_reading, quantise

    b = DiagramBuilder()
    enc = b.AddSystem(Encoders(True))
    fs = b.AddSystem(ForceSensors(1000.0, noise_vector(0.0125, 6e-5), seed=4))
    b.ExportInput(enc.get_input_port(), "x")
    b.ExportInput(fs.get_input_port(), "w")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    rng = np.random.default_rng(2)
    x, w = rng.normal(0.0, 0.5, 20), rng.normal(0.0, 2.0, 12)
    d.get_input_port(0).FixValue(ctx, x)
    d.get_input_port(1).FixValue(ctx, w)
    ctx.SetTime(0.0123)
    got = enc.get_output_port().Eval(enc.GetMyContextFromRoot(ctx))
    np.testing.assert_array_equal(got[:10], quantise(x[:10], ENCODER_RESOLUTION))
    np.testing.assert_array_equal(got[10:], x[10:])
    reading = fs.get_output_port().Eval(fs.GetMyContextFromRoot(ctx))
    np.testing.assert_array_equal(reading, force_sensor_reading(w, fs._noise[12]))


def test_supervisor_fast_path_equals_its_full_path():
    """The per-step fast path gives the full law's output, flags and memory wherever it applies
    (inside the soft walls too), and leaves for the full law on any non-finite entry."""
    from iras_drake.control.supervisor import SupervisorLaw

    rng = np.random.default_rng(5)
    for mode in ("active", "passive"):
        fast, full = SupervisorLaw(mode=mode), SupervisorLaw(mode=mode)
        full._fast = lambda *a: None  # the full law only
        lo, hi = fast.soft_lower, fast.soft_upper
        bias = rng.normal(0.0, 0.1, 10)
        used = 0
        for k in range(300):
            u = rng.uniform(0.0, 1.0, 10)
            if k % 3 == 0:  # in or near a wall at one end
                u = np.where(rng.uniform(size=10) < 0.5, 0.01 * u, 1.0 - 0.01 * u)
            q = lo + (hi - lo) * np.clip(u, 1e-6, 1 - 1e-6)
            v = fast._fast_v * rng.uniform(-0.99, 0.99, 10)
            cmd = rng.normal(0.0, 2.0, 10) * (3.0 if k % 7 == 0 else 1.0)
            presence = (1.0, 0.0) if k % 50 == 10 else (1.0, 1.0)  # a hand off: braking, then back
            used += fast._fast(cmd, q, v, presence, 0.0, bias) is not None
            fast.set_state(full.get_state())
            a = fast.step(cmd, q, v, presence, 0.0, bias)
            b = full.step(cmd, q, v, presence, 0.0, bias)
            np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(fast.flags, full.flags)
            np.testing.assert_array_equal(fast.get_state(), full.get_state())
        assert used > 100  # the fast path did run
    for bad in ("cmd", "q", "v", "bias"):
        args = {"cmd": cmd.copy(), "q": q.copy(), "v": v.copy(), "bias": bias.copy()}
        args[bad][3] = np.nan
        assert fast._fast(args["cmd"], args["q"], args["v"], (1.0, 1.0), 0.0, args["bias"]) is None
    assert fast._fast(cmd, q, v, (1.0, np.nan), 0.0, bias) is None
    assert fast._fast(cmd, q, v, (1.0, 1.0), np.nan, bias) is None


def test_supervisor_fast_path_on_the_state_vector_equals_the_full_law():
    """The adapter's in-place all-clear path (:meth:`SupervisorLaw.fast_into`) gives bit for bit
    what restoring the law from the state vector, stepping the full law and saving it gives, and
    writes nothing (returns False) wherever the full law has work to do: a hand off, braking or
    holding, an e-stop, a fault, an unhealthy monitor, a non-finite entry."""
    from iras_drake.control.supervisor import FLAG_NAMES, SupervisorLaw

    rng = np.random.default_rng(7)
    law, full = SupervisorLaw(mode="active"), SupervisorLaw(mode="active")
    full._fast = lambda *a: None  # the full law only
    lo, hi = law.soft_lower, law.soft_upper
    x = None
    taken = {True: 0, False: 0}
    for k in range(400):
        u = rng.uniform(0.0, 1.0, 10)
        if k % 3 == 0:
            u = np.where(rng.uniform(size=10) < 0.5, 0.01 * u, 1.0 - 0.01 * u)
        q = lo + (hi - lo) * np.clip(u, 1e-6, 1 - 1e-6)
        v = law._fast_v * rng.uniform(-0.99, 0.99, 10)
        cmd = rng.normal(0.0, 2.0, 10) * (3.0 if k % 7 == 0 else 1.0)
        bias = rng.normal(0.0, 0.1, 10)
        presence = np.array([1.0, 0.0]) if k % 50 == 10 else np.array([1.0, 1.0])
        estop = 1.0 if k % 97 == 40 else 0.0
        monitors = ([1.0], [0.0], [np.nan], [np.inf], [-np.inf], [0.5], [0.0, 0.2], [0.0, 0.7], [-1.0])
        health = None if k % 11 else np.array(monitors[(k // 11) % len(monitors)])
        if k % 13 == 5:
            (cmd if k % 2 else q)[2] = np.nan
        if x is None:
            full.step(cmd, q, v, presence, estop, bias)
            x = full.get_state()
            continue
        xf, out, flags = x.copy(), np.full(10, -7.0), np.full(len(FLAG_NAMES), -7.0)
        ok = law.fast_into(xf, cmd, q, v, presence, estop, bias, health, out, flags)
        full.set_state(x)
        want = full.step(cmd, q, v, presence, estop, bias, None, health)
        taken[ok] += 1
        if ok:
            np.testing.assert_array_equal(out, want)
            np.testing.assert_array_equal(flags, full.flags)
            np.testing.assert_array_equal(xf, full.get_state())
        else:
            np.testing.assert_array_equal(xf, x)
            assert (out == -7.0).all() and (flags == -7.0).all()
        x = full.get_state()
    assert taken[True] > 150 and taken[False] > 30, taken


def test_every_project_system_keeps_the_witness_query_in_cpp():
    """Every LeafSystem of ``iras_drake.systems`` derives from the project's base, whose
    ``DoGetWitnessFunctions`` is Drake's C++ binding (so pybind11 caches it as not overridden
    instead of looking it up by name at every plant step)."""
    import importlib
    import inspect
    import pkgutil

    from pydrake.systems.framework import LeafSystem as DrakeLeafSystem

    import iras_drake.systems as pkg
    from iras_drake.systems.base import LeafSystem

    found = []
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"iras_drake.systems.{info.name}")
        for cls in vars(mod).values():
            if (inspect.isclass(cls) and issubclass(cls, DrakeLeafSystem) and cls.__module__ == mod.__name__
                    and cls is not LeafSystem):
                found.append(cls)
                assert issubclass(cls, LeafSystem), cls
                assert cls.DoGetWitnessFunctions is DrakeLeafSystem.GetWitnessFunctions, cls
    assert len(found) >= 20


def test_a_project_system_can_still_declare_a_witness_function():
    """A subclass that overrides ``DoGetWitnessFunctions`` gets its witness: x' = 1 from 0, the
    witness x - 0.5 publishes once, at t = 0.5 s (to the integrator's accuracy)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import PublishEvent, WitnessFunctionDirection

    from iras_drake.systems.base import LeafSystem

    class Clock(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self.DeclareContinuousState(1)
            self.times: list[float] = []
            self._w = self.MakeWitnessFunction(
                "half", WitnessFunctionDirection.kPositiveThenNonPositive,
                lambda c: 0.5 - c.get_continuous_state_vector()[0],
                PublishEvent(lambda c, e: self.times.append(c.get_time())))

        def DoCalcTimeDerivatives(self, context, derivatives) -> None:  # noqa: N802 (Drake's name)
            derivatives.get_mutable_vector().SetAtIndex(0, 1.0)

        def DoGetWitnessFunctions(self, context):  # noqa: N802 (Drake's name)
            return [self._w]

    sys_ = Clock()
    sim = Simulator(sys_)
    sim.get_mutable_context().SetAccuracy(1e-6)
    sim.AdvanceTo(1.0)
    assert len(sys_.times) == 1 and abs(sys_.times[0] - 0.5) < 1e-3


def test_the_trial_player_s_compiled_path_is_drake_s_piecewise_polynomial_bit_for_bit():
    """The intended state (q, v) of a plan, evaluated from its arrays by one compiled call,
    equals Drake's ``PiecewisePolynomial.value`` of the path and of its derivative, at random
    times, at every break and beyond both ends; for the cubic of recorded samples and the
    straight line of a two-sample plan."""
    from pydrake.systems.framework import BasicVector

    from iras_drake.systems.trial_player import TrialPlan, TrialPlayer

    rng = np.random.default_rng(21)
    t = np.cumsum(rng.uniform(0.005, 0.05, 300))
    q = np.cumsum(rng.normal(0.0, 0.01, (300, N_JOINTS)), axis=0)
    for plan in (TrialPlan.of(t, q), TrialPlan.of(t[:2], q[:2])):
        player = TrialPlayer(plan)
        ctx = player.CreateDefaultContext()
        out = BasicVector(2 * N_JOINTS)
        vel = plan.intent.derivative(1)
        times = np.r_[plan.intent.get_segment_times(), np.sort(rng.uniform(t[0] - 1.0, t[-1] + 1.0, 2000)),
                      rng.uniform(t[0] - 1.0, t[-1] + 1.0, 100)]  # in order, then jumping between blocks
        for s in times:
            ctx.SetTime(float(s))
            player._calc_intent(ctx, out)
            want = np.r_[plan.intent.value(s)[:, 0], vel.value(s)[:, 0]]
            assert np.array_equal(out.get_value().view(np.int64), want.view(np.int64)), s


def test_the_trial_player_s_signals_are_drake_s_held_values_bit_for_bit():
    """The signals (labels, tools, footswitch) of a plan, held from each frame on and read by
    the compiled call a block of segments at a time, equal Drake's ``value`` of the held
    trajectory at every frame, between frames and beyond both ends, unknown labels included."""
    from pydrake.systems.framework import BasicVector

    from iras_drake.systems.trial_player import SIGNALS, TrialPlan, TrialPlayer

    rng = np.random.default_rng(22)
    n = 700  # more than five blocks
    t = np.cumsum(rng.uniform(0.005, 0.05, n))
    q = np.zeros((n, N_JOINTS))
    plan = TrialPlan.of(t, q, tools=rng.integers(0, 5, (n, 2)), footswitch=rng.integers(0, 2, n),
                        subtask=rng.integers(-1, 4, n), primitive=rng.integers(-1, 9, (n, 2)))
    player = TrialPlayer(plan)
    ctx = player.CreateDefaultContext()
    out = BasicVector(len(SIGNALS))
    lo, hi = t[0] - 1.0, t[-1] + 2.0
    times = np.r_[t, np.sort(rng.uniform(lo, hi, 3000)), rng.uniform(lo, hi, 100)]  # in order, then jumping
    for s in times:
        ctx.SetTime(float(s))
        player._calc_signals(ctx, out)
        want = plan.signals.value(s)[:, 0]
        assert np.array_equal(out.get_value().view(np.int64), want.view(np.int64)), s


def test_a_trial_plan_of_the_wrong_shape_is_refused_before_it_is_played():
    """The compiled outputs read ten path rows and six signal rows: a plan with other rows is a
    ConfigError naming the field, when it is set, not memory read past its arrays."""
    import pytest
    from pydrake.trajectories import PiecewisePolynomial

    from iras_drake.errors import ConfigError
    from iras_drake.systems.trial_player import TrialPlan, TrialPlayer

    good = TrialPlan.still(np.zeros(N_JOINTS))
    player = TrialPlayer(good)
    ctx = player.CreateDefaultContext()
    short = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="TrialPlan.intent"):
        player.set_plan(ctx, TrialPlan(short, good.signals))
    with pytest.raises(ConfigError, match="TrialPlan.signals"):
        player.set_plan(ctx, TrialPlan(good.intent, short))
    with pytest.raises(ConfigError, match="TrialPlan.intent"):
        TrialPlayer(TrialPlan(short, good.signals))
