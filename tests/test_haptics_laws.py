"""Pure haptic laws: force control, friction compensation, haptic cue, supervisor, configs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from iras_drake.config import ConfigError, from_dict
from iras_drake.control.config import (
    CompensationConfig,
    ForceControlConfig,
    FrictionIdConfig,
    HapticCueConfig,
    SupervisorConfig,
)
from iras_drake.control.force_control import ForceControlLaw, axis_radii, cartesian_to_joint
from iras_drake.control.friction_compensation import (
    CompensatorInputs,
    DisturbanceObserverCompensator,
    MotionBasedCompensator,
    make_compensator,
    observer_gains,
)
from iras_drake.control.haptic_cue import HapticCueLaw, ReferencePath, cue_force
from iras_drake.control.supervisor import (
    FLAG_NAMES,
    SupervisorLaw,
    check_hold,
    hold_spectral_radius,
    stable_hold_time_constant,
)
from iras_drake.conventions import ARC_RADIUS_M, JOINT_LOWER, JOINT_UPPER
from iras_drake.device.host import DeviceLinkConfig
from iras_drake.trainer.friction import PITCH_THESIS
from iras_drake.trainer.kinematics import arm_jacobian_world, tip_position_world

# --- configs ------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls,data,field", [
    (ForceControlConfig, {"kpf": -1.0}, "force_control.kpf"),
    (ForceControlConfig, {"kvf": 3.0}, "force_control.kvf"),
    (HapticCueConfig, {"max_force_n": 50.0}, "haptic_cue.max_force_n"),
    (HapticCueConfig, {"threshold_m": -0.1}, "haptic_cue.threshold_m"),
    (HapticCueConfig, {"phi_n_per_m": float("nan")}, "haptic_cue.phi_n_per_m"),
    (SupervisorConfig, {"max_effort": [1, 2, 3]}, "supervisor.max_effort"),
    (SupervisorConfig, {"hold_time_constant_s": 0.0}, "supervisor.hold_time_constant_s"),
    (DeviceLinkConfig, {"loop_delay_periods": 0}, "device.loop_delay_periods"),
    (DeviceLinkConfig, {"loop_delay_periods": 51}, "device.loop_delay_periods"),
    (CompensationConfig, {"method": "magic"}, "method"),
    (CompensationConfig, {"observer_bandwidth_hz": 1e6}, "compensation.observer_bandwidth_hz"),
    (FrictionIdConfig, {"repetitions": 0}, "friction_id.repetitions"),
    (FrictionIdConfig, {"axes": ["roll"]}, "friction_id.axes[0]"),
])
def test_bad_config_values_are_refused_naming_the_field(cls, data, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        from_dict(cls, data)


# --- force control ------------------------------------------------------------------------------


def test_force_law_open_loop_renders_desired_force_times_radius_plus_gravity():
    law = ForceControlLaw(ForceControlConfig(kpf=0.0, kvf=0.0))
    f_des = np.arange(10.0)
    g = np.full(10, 0.3)
    tau = law.step(f_des, np.zeros(10), gravity=g)
    r = axis_radii()
    assert r[0] == ARC_RADIUS_M and r[3] == 1.0
    np.testing.assert_allclose(tau, f_des * r + 0.3)


def test_force_law_proportional_term_acts_on_the_force_error():
    law = ForceControlLaw(ForceControlConfig(kpf=2.0, kvf=0.0, gravity_compensation=False))
    tau = law.step(np.full(10, 3.0), np.full(10, 1.0))
    np.testing.assert_allclose(tau, (3.0 + 2.0 * 2.0) * axis_radii())


def test_cartesian_force_maps_through_the_tip_jacobian_like_virtual_work():
    rng = np.random.default_rng(3)
    q = np.array([0.2, -0.1, 0.3, 0.12, 0.2, -0.3, 0.2, 0.0, 0.15, 0.1])
    f = rng.normal(size=(2, 3))
    tau = cartesian_to_joint(q, f)
    dq = rng.normal(size=10) * 1e-6
    dp = tip_position_world(q + dq) - tip_position_world(q)
    assert tau @ dq == pytest.approx(float(np.sum(f * dp)), rel=1e-4)


def test_scalar_cartesian_map_equals_the_transposed_world_jacobian():
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = rng.uniform(-0.6, 0.6, size=10)
        q[[3, 8]] = rng.uniform(0.05, 0.25, size=2)
        f = rng.normal(size=(2, 3))
        want = np.concatenate([arm_jacobian_world(q[:5]).T @ f[0], arm_jacobian_world(q[5:]).T @ f[1]])
        np.testing.assert_allclose(cartesian_to_joint(q, f), want, rtol=0, atol=1e-12)


# --- friction compensation ----------------------------------------------------------------------


def test_motion_based_compensation_equals_eq317_at_steady_velocity():
    comp = MotionBasedCompensator((PITCH_THESIS,), dt=1e-3, velocity_filter_hz=50.0,
                                  velocity_deadband_mps=1e-3)  # velocity from the encoder positions
    v_c, f = 0.03, 4.0
    w = v_c / ARC_RADIUS_M
    for k in range(500):
        out = comp.step(CompensatorInputs(q=np.array([w * k * 1e-3]), v=np.zeros(1), f_des=np.array([f])))
    p = PITCH_THESIS
    expected = p.mu_e * f + (p.a2 * f * f + p.a1 * f + p.a0 - p.mu_e * f) * np.exp(-(v_c / p.v_s) ** 2)
    assert out[0] == pytest.approx(expected, rel=1e-6)


def test_observer_places_its_three_poles_where_asked():
    dt, w = 1e-3, 2 * np.pi * 20
    L = observer_gains(w, dt)
    a = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1]])
    c = np.array([[1.0, 0, 0]])
    err = (np.eye(3) - np.outer(L, c)) @ a
    eig = np.linalg.eigvals(err)
    np.testing.assert_allclose(np.abs(eig), np.exp(-w * dt), rtol=1e-3)


def test_observer_finds_a_constant_disturbance_on_a_mass_at_rest_without_velocity():
    """A mass held still by a stick force: no velocity, yet the observer sees the force balance."""
    m, dt = 2.0, 1e-3
    dob = DisturbanceObserverCompensator(np.ones(1), dt, bandwidth_hz=20.0, default_inertia=m)
    x = v = 0.0
    tau_app, tau_hand = np.array([1.5]), np.array([0.0])
    for _ in range(600):
        comp = dob.step(CompensatorInputs(q=np.array([x]), v=np.array([v]), f_des=np.zeros(1),
                                          tau_applied=tau_app, tau_hand=tau_hand, inertia=np.array([m])))
        # stiction holds the mass: the disturbance is exactly -applied
    assert v == 0.0
    assert comp[0] == pytest.approx(1.5, abs=0.01)  # compensation = -d_hat = +applied


def test_a_non_finite_sample_gives_a_finite_compensation():
    """A lost encoder / sensor sample (nan, inf) gives a finite compensation and does not spoil
    the observer: it goes on finite and close to an observer that never saw the sample; on
    finite samples two observers in the same state give bit-identical outputs (the fast paths
    change nothing)."""
    cfg = CompensationConfig(method="dob")
    clean, hit = make_compensator(cfg, dt=1e-3), make_compensator(cfg, dt=1e-3)
    rng = np.random.default_rng(5)
    for k in range(200):
        q = 0.01 * np.sin(0.05 * k + np.arange(10))
        inp = CompensatorInputs(q=q, v=np.full(10, 0.1), f_des=np.ones(10), tau_applied=rng.normal(size=10),
                                tau_hand=np.zeros(10), inertia=np.full(10, 0.3))
        a = clean.step(inp)
        if k == 100:
            bad = dataclasses.replace(inp, q=np.where(np.arange(10) == 2, np.nan, q),
                                      tau_hand=np.full(10, np.inf))
            out = hit.step(bad)
            assert np.all(np.isfinite(out))
            spoiled = make_compensator(cfg, dt=1e-3)
            spoiled.set_state(hit.get_state())
            for _ in range(50):  # the observer that saw the bad sample goes on, finite
                after = spoiled.step(inp)
                observer = spoiled.get_state()[:1 + 4 * 10]  # init, q, v, a_d, u_prev
                assert np.all(np.isfinite(after)) and np.all(np.isfinite(observer))
            hit.set_state(clean.get_state())  # the held state goes on as if nothing happened
        else:
            np.testing.assert_array_equal(hit.step(inp), a)


def test_make_compensator_builds_each_method():
    for method in ("none", "motion_based", "dob"):
        c = make_compensator(CompensationConfig(method=method), dt=1e-3)
        out = c.step(CompensatorInputs(q=np.zeros(10), v=np.full(10, 0.5), f_des=np.ones(10),
                                       tau_applied=np.zeros(10), tau_hand=np.zeros(10)))
        assert out.shape == (10,) and np.all(np.isfinite(out))
        assert np.all(np.abs(out) <= CompensationConfig().max_compensation_n + 1e-12)


# --- haptic cue ---------------------------------------------------------------------------------


def _line_path():
    t = np.linspace(0, 2, 201)
    pts = np.zeros((t.size, 2, 3))
    pts[:, :, 0] = 0.05 * t[:, None]
    return ReferencePath(t, pts)


def test_cue_is_zero_inside_the_threshold_and_bounded_outside():
    cfg = HapticCueConfig(phi_n_per_m=200.0, threshold_m=0.005, max_force_n=2.0, rate_limit_n_per_s=1e3)
    law = HapticCueLaw(cfg, _line_path(), dt=1e-3)
    tips = np.array([[0.02, 0.004, 0.0], [0.03, 0.0, -0.003]])
    for _ in range(50):
        f = law.step(0.0, tips)
    np.testing.assert_allclose(f, 0.0)
    far = np.array([[0.02, 0.5, 0.0], [0.03, 0.0, 0.008]])
    for _ in range(200):
        f = law.step(0.0, far)
    assert np.linalg.norm(f[0]) == pytest.approx(2.0)  # bounded
    np.testing.assert_allclose(f[0] / np.linalg.norm(f[0]), [0, -1, 0], atol=1e-9)  # back to the path
    np.testing.assert_allclose(f[1], [0, 0, -200 * 0.008], atol=1e-9)  # eq 3.13: phi (t_m - t_n)


def test_cue_force_is_rate_limited():
    cfg = HapticCueConfig(phi_n_per_m=1000.0, threshold_m=0.001, max_force_n=3.0, rate_limit_n_per_s=30.0)
    law = HapticCueLaw(cfg, _line_path(), dt=1e-3)
    far = np.array([[0.02, 0.1, 0.0], [0.03, 0.1, 0.0]])
    prev = np.zeros((2, 3))
    for _ in range(150):
        f = law.step(0.0, far)
        assert np.all(np.linalg.norm(f - prev, axis=1) <= 30.0 * 1e-3 + 1e-12)
        prev = f
    assert np.linalg.norm(f[0]) == pytest.approx(3.0)


def test_progress_reference_never_moves_backwards_and_projects_on_the_path():
    cfg = HapticCueConfig(reference_point="progress", window_s=0.5, threshold_m=0.0)
    law = HapticCueLaw(cfg, _line_path(), dt=1e-3)
    ref = law.reference_point(0.0, np.array([[0.02, 0.01, 0.0], [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(ref[0], [0.02, 0.0, 0.0], atol=1e-12)
    law.reference_point(0.0, np.array([[0.04, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    back = law.reference_point(0.0, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert back[0, 0] >= 0.04 - 1e-12


def test_thesis_profile_steps_at_the_threshold_deadband_is_continuous():
    d = np.array([0.0051, 0.0, 0.0])
    assert np.linalg.norm(cue_force(d, 100.0, 0.005, "thesis")) == pytest.approx(0.51)
    assert np.linalg.norm(cue_force(d, 100.0, 0.005, "deadband")) == pytest.approx(0.01)


# --- supervisor ---------------------------------------------------------------------------------

finite_or_not = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                          st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e308]))
vec10 = st.lists(finite_or_not, min_size=10, max_size=10)


@settings(max_examples=200, deadline=None)
@given(cmd=vec10, q=vec10, v=vec10, bias=vec10, inertia=vec10,
       presence=st.lists(finite_or_not, min_size=2, max_size=2), estop=finite_or_not,
       mode=st.sampled_from(["active", "passive"]), steps=st.integers(1, 3))
def test_supervisor_output_never_exceeds_its_bounds(cmd, q, v, bias, inertia, presence, estop, mode, steps):
    cfg = SupervisorConfig()
    law = SupervisorLaw(cfg, mode=mode)
    bound = np.tile(cfg.max_effort, 2)
    for _ in range(steps):
        out = law.step(cmd, q, v, presence, estop, bias, inertia)
        assert out.shape == (10,)
        assert np.all(np.isfinite(out))
        assert np.all(np.abs(out) <= bound)
    arrays = [cmd, q, v, bias, inertia, presence, [estop]]
    if not all(np.all(np.isfinite(a)) for a in arrays):
        assert law.flags[FLAG_NAMES.index("fault")] == 1.0


MID = 0.5 * (JOINT_LOWER + JOINT_UPPER)


def test_passive_presence_loss_leaves_only_the_gravity_hold():
    law = SupervisorLaw(SupervisorConfig(), mode="passive")
    bias = np.full(10, 0.1)
    out = law.step(np.full(10, 0.4), MID, np.zeros(10), presence=(0.0, 1.0), bias=bias)
    np.testing.assert_allclose(out[:5], 0.1)
    np.testing.assert_allclose(out[5:], 0.4)


def test_nan_command_is_not_passed_and_raises_the_fault_flag():
    law = SupervisorLaw(SupervisorConfig(), mode="passive")
    cmd = np.full(10, 0.2)
    cmd[6] = np.nan
    out = law.step(cmd, MID, np.zeros(10), bias=np.zeros(10))
    assert law.flags[FLAG_NAMES.index("fault")] == 1.0
    np.testing.assert_allclose(out[5:], 0.0)  # right arm: haptic output to zero
    np.testing.assert_allclose(out[:5], 0.2)


def test_soft_wall_pushes_back_before_the_limit():
    cfg = SupervisorConfig(soft_limit_fraction=0.005)  # the wall region, outside the soft limits
    law = SupervisorLaw(cfg, mode="passive")
    q = MID.copy()
    q[0] = JOINT_UPPER[0] - 0.5 * cfg.wall_width[0]
    q[1] = JOINT_LOWER[1] + 0.25 * cfg.wall_width[1]
    out = law.step(np.zeros(10), q, np.zeros(10))
    assert out[0] == pytest.approx(-cfg.wall_stiffness[0] * 0.5 * cfg.wall_width[0])
    assert out[1] == pytest.approx(cfg.wall_stiffness[1] * 0.75 * cfg.wall_width[1])
    assert law.flags[FLAG_NAMES.index("in_wall")] == 1.0


def test_active_presence_loss_brakes_a_moving_mass_to_rest_and_holds():
    """Unit masses per joint moving at 2 rad/s: at rest within 50 ms of the hand leaving, then held."""
    cfg = SupervisorConfig()
    m = np.full(10, 0.045)
    law = SupervisorLaw(cfg, mode="active", default_inertia=m)
    dt = 1e-3
    q, v = MID.copy(), np.full(10, 0.5)
    v[:2] = 2.0
    rest_t = None
    for k in range(200):
        tau = law.step(np.zeros(10), q, v, presence=(0.0, 0.0), bias=np.zeros(10), inertia=m)
        v = v + dt * tau / m
        q = q + dt * v
        if rest_t is None and np.all(np.abs(v) < np.tile(cfg.rest_speed, 2)):
            rest_t = (k + 1) * dt
    assert rest_t is not None and rest_t <= 0.05
    assert np.all(np.abs(v) < 1e-3)
    assert law.flags[FLAG_NAMES.index("holding_left")] == 1.0


def _late_speed_of_a_delayed_hold(tc: float, period: float, delay: int) -> float:
    """The law's stop on masses it reads ``delay`` periods late (its effort acting over the next
    period): the largest joint speed in the last 0.2 s of 2 s after the hands leave."""
    from collections import deque

    cfg = SupervisorConfig(hold_time_constant_s=tc, period_s=period)
    m = np.full(10, 0.045)
    law = SupervisorLaw(cfg, mode="active", default_inertia=m)
    q, v = MID.copy(), np.full(10, 0.005)
    seen = deque([(q.copy(), v.copy())] * delay)
    n = int(round(2.0 / period))
    late = 0.0
    for k in range(n):
        seen.append((q.copy(), v.copy()))
        q_read, v_read = seen.popleft()
        tau = law.step(np.zeros(10), q_read, v_read, presence=(0.0, 0.0), bias=np.zeros(10), inertia=m)
        v = v + period * tau / m
        q = q + period * v
        if k >= n - int(round(0.2 / period)):
            late = max(late, float(np.abs(v).max()))
    return late


@pytest.mark.parametrize("tc,period,delay", [
    (0.005, 0.001, 1), (0.005, 0.001, 2), (0.005, 0.001, 3), (0.005, 0.002, 2), (0.01, 0.002, 2),
    (0.0087, 0.001, 4), (0.005, 0.001, 5), (0.02, 0.002, 5),
])
def test_the_hold_s_spectral_radius_tells_whether_the_stop_settles_at_a_delay(tc, period, delay):
    """The supervisor's own stop on masses read late: it settles where the radius is below 1 and
    rings up where it is above (5 ms at 1 kHz: settles read 2 periods late, not 3)."""
    r = hold_spectral_radius(tc, period, delay)
    late = _late_speed_of_a_delayed_hold(tc, period, delay)
    assert abs(r - 1.0) > 0.02  # (the cases are clear of the edge)
    if r < 1.0:
        assert late < 1e-5, (r, late)
    else:
        assert late > 0.005, (r, late)  # faster than it was when the hands left


def test_the_brake_before_the_hold_settles_wherever_the_hold_does():
    """The stop's braking, ``-v / time_constant_s`` read ``d`` periods late, on a grid of periods
    per time constant and delays: wherever the hold's radius is below 1, so is the brake's."""
    for d in range(0, 10):
        for x in np.linspace(0.01, 1.0, 100):  # period / time constant
            a = np.eye(d + 1, k=-1)
            a[0, 0], a[0, d] = 1.0, a[0, d] - x  # v_k+1 = v_k - x v_k-d
            brake = np.abs(np.linalg.eigvals(a)).max()
            if hold_spectral_radius(1.0, x, d) < 1.0:
                assert brake < 1.0, (d, x)


def test_the_stable_hold_time_constant_is_the_fastest_that_settles_one_period_later():
    for period, delay in ((0.001, 1), (0.002, 1), (0.001, 4), (0.002, 4), (0.001, 40)):
        tc = stable_hold_time_constant(period, delay)
        assert hold_spectral_radius(tc, period, delay + 1) < 1.0
        assert hold_spectral_radius(tc - 0.1 * period, period, delay + 1) >= 1.0 - 1e-9
        assert all(hold_spectral_radius(tc * f, period, delay + 1) < 1.0 for f in (1.3, 2.0, 5.0, 30.0))
        check_hold(SupervisorConfig(hold_time_constant_s=tc, period_s=period), delay, "test")
        faster = SupervisorConfig(hold_time_constant_s=tc - 0.1 * period, period_s=period)
        with pytest.raises(ConfigError, match="supervisor.hold_time_constant_s"):
            check_hold(faster, delay, "test")


def test_supervisor_config_is_a_plain_dataclass():
    assert dataclasses.is_dataclass(SupervisorConfig())


def test_observer_leaves_unsensed_joints_alone():
    """The grasp has no force sensor: a user's grasp torque must not be 'compensated' away."""
    dob = make_compensator(CompensationConfig(method="dob", observer_model_feedforward=False), dt=1e-3)
    for _ in range(300):
        out = dob.step(CompensatorInputs(q=np.full(10, 0.1), v=np.zeros(10), f_des=np.zeros(10),
                                         tau_applied=np.full(10, 0.01), tau_hand=np.zeros(10),
                                         inertia=np.full(10, 0.05)))
    assert out[4] == 0.0 and out[9] == 0.0
    assert out[0] == pytest.approx(0.01 / ARC_RADIUS_M, rel=0.05)
