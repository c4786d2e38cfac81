"""The force controller's, the friction compensators' and the intention-aware cue's per-step fast
paths (``step_into``: the history read from one vector and written into another, ``out=`` ufuncs)
give bit for bit what the readable route ``set_state(x); step(...); get_state()`` gives, on
sequences with first samples, non-finite and non-positive inputs, and leave the law's own history
alone."""

from __future__ import annotations

import numpy as np
import pytest

from iras_drake.control.config import CompensationConfig, ForceControlConfig
from iras_drake.control.force_control import ForceControlLaw
from iras_drake.control.friction_compensation import (
    CompensatorInputs,
    DisturbanceObserverCompensator,
    FrictionCompensator,
    MotionBasedCompensator,
    make_compensator,
)
from iras_drake.trainer.friction import default_axes

N = 10
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the spoiled samples overflow


def _bits(a) -> np.ndarray:
    return np.asarray(a, dtype=float).view(np.int64)  # signed zeros and NaN payloads too


def _same_bits(a, b) -> bool:
    return np.array_equal(_bits(a), _bits(b))


def _counted(monkeypatch, cls, method: str) -> list[int]:
    """Count the calls of ``cls.method`` (the plain route of a fast path)."""
    calls, f = [0], getattr(cls, method)

    def counted(*a, **k):
        calls[0] += 1
        return f(*a, **k)

    monkeypatch.setattr(cls, method, counted)
    return calls


def _spoil(rng, x: np.ndarray, p: float) -> np.ndarray:
    """``x`` with, at probability ``p``, one entry replaced by nan, +inf, -inf or -0.0."""
    x = np.array(x, dtype=float)
    if rng.random() < p:
        x[rng.integers(x.size)] = rng.choice([np.nan, np.inf, -np.inf, -0.0])
    return x


@pytest.mark.parametrize("cfg", [
    ForceControlConfig(kpf=2.0, kvf=0.05, period_s=0.002),
    ForceControlConfig(kpf=1.0, kvf=0.0, gravity_compensation=False, period_s=0.001),
])
def test_the_force_laws_step_into_is_its_step_bit_for_bit(cfg, monkeypatch):
    plain_route = _counted(monkeypatch, ForceControlLaw, "_step_into_plain")
    rng = np.random.default_rng(3)
    fast, plain = ForceControlLaw(cfg), ForceControlLaw(cfg)
    x = np.zeros(fast.get_state().size)  # a Drake state starts at zeros: not started
    mine = fast.get_state().copy()
    spoiled = 0
    for k in range(4000):
        f_des = _spoil(rng, rng.normal(0.0, 2.0, N) * (rng.random() < 0.9), 0.03)
        f_hap = _spoil(rng, f_des + rng.normal(0.0, 0.3, N), 0.03)
        grav = None if k % 7 == 3 else _spoil(rng, rng.normal(0.0, 1.0, N), 0.01)
        comp = None if k % 5 == 1 else rng.normal(0.0, 0.5, N)
        if k % 500 == 250:
            x = np.zeros_like(x)  # restarted
        spoiled += not (np.isfinite(f_des).all() and np.isfinite(f_hap).all())
        plain.set_state(x)
        want_tau = plain.step(f_des, f_hap, grav, comp)
        want_x = plain.get_state()
        out, tau = np.full_like(x, 7.0), np.full(N, 7.0)
        fast.step_into(x, out, f_des, f_hap, grav, comp, tau)
        assert _same_bits(tau, want_tau), k
        assert _same_bits(out, want_x), k
        x = out
    assert _same_bits(fast.get_state(), mine)  # its own history untouched
    assert spoiled > 100 and spoiled <= plain_route[0] < 1000  # both routes were taken


def _compensators():
    axes = default_axes()
    return {
        "dob_model": lambda: make_compensator(CompensationConfig(method="dob"), dt=0.002),
        "dob_plain": lambda: make_compensator(
            CompensationConfig(method="dob", observer_model_feedforward=False), dt=0.001),
        "dob_bounded": lambda: DisturbanceObserverCompensator(
            np.array([a.radius_m for a in axes + axes]), 0.002, 15.0,
            model=MotionBasedCompensator(axes, 0.002, from_position=False, gain=0.8,
                                         max_compensation_n=0.5),
            gain=0.9, max_compensation_n=1.0),
        "motion_position": lambda: make_compensator(
            CompensationConfig(method="motion_based", gain=0.7, max_compensation_n=0.8), dt=0.002),
        "motion_velocity": lambda: make_compensator(
            CompensationConfig(method="motion_based", velocity_from_position=False), dt=0.002),
        "none": lambda: make_compensator(CompensationConfig(method="none"), dt=0.002),
    }


@pytest.mark.parametrize("name", sorted(_compensators()))
def test_each_compensators_step_into_is_its_step_bit_for_bit(name, monkeypatch):
    plain_route = _counted(monkeypatch, FrictionCompensator, "_shadow_copy")
    make = _compensators()[name]
    fast, plain = make(), make()
    rng = np.random.default_rng(11)
    n = plain.get_state().size
    x = np.zeros(n)  # the system's state starts at zeros
    mine = fast.get_state().copy()
    q = rng.uniform(-0.3, 0.3, N)
    spoiled = 0
    f_des = np.abs(rng.normal(0.0, 2.0, N))
    for k in range(3000):
        q = q + rng.normal(0.0, 2e-4, N) * (rng.random(N) < 0.7)
        if k % 10 == 0:  # the cue changes the request every few steps, or leaves it at zero
            f_des = np.abs(rng.normal(0.0, 2.0, N)) * (rng.random() < 0.7)
        v = rng.normal(0.0, 0.05, N) * (rng.random(N) < 0.5)
        inp = dict(q=_spoil(rng, q, 0.01), v=_spoil(rng, v, 0.01), f_des=_spoil(rng, f_des, 0.01),
                   tau_applied=_spoil(rng, rng.normal(0.0, 1.0, N), 0.01),
                   tau_hand=_spoil(rng, rng.normal(0.0, 0.5, N), 0.01),
                   tau_gravity=_spoil(rng, rng.normal(0.0, 2.0, N), 0.01),
                   inertia=_spoil(rng, rng.uniform(0.01, 0.2, N), 0.05))
        if k % 97 == 5:
            inp["inertia"] = -inp["inertia"] if k % 2 else None
        if k % 211 == 7:
            inp["tau_hand"] = None
        if k % 20 == 10:
            x = np.zeros(n)  # restarted now and then
        spoiled += not all(np.isfinite(a).all() for a in inp.values() if a is not None)
        plain.set_state(x)
        want_f = plain.step(CompensatorInputs(**inp))
        want_x = plain.get_state()
        out, f = np.full(n, 7.0), np.full(N, 7.0)
        fast.step_into(x, out, inp["q"], inp["v"], inp["f_des"], inp["tau_applied"], inp["tau_hand"],
                       inp["tau_gravity"], inp["inertia"], f)
        assert _same_bits(f, want_f), k
        assert _same_bits(out, want_x), k
        x = out
    assert _same_bits(fast.get_state(), mine)  # its own history untouched
    assert spoiled > 100
    if name != "none":
        assert 20 < plain_route[0] < 1500, plain_route  # both routes were taken
    assert name == "none" or np.count_nonzero(want_f) > 0


def test_the_unrolled_handle_wrench_map_is_jt_tip_wrench_bit_for_bit():
    from iras_drake.control.force_control import jt_tip_wrench
    from iras_drake.systems.force_controller import wrench_to_joint

    rng = np.random.default_rng(4)
    for _ in range(2000):
        q = rng.uniform(-1.5, 1.5, N) * rng.choice([1e-3, 1.0, 30.0])
        w = rng.normal(0.0, 5.0, 12) * (rng.random(12) < 0.8)
        off = float(rng.choice([0.0, 0.05, 0.12]))
        wl = w.tolist()
        want = np.array(jt_tip_wrench(q, wl[0:3] + wl[6:9], wl[3:6] + wl[9:12], off))
        assert _same_bits(wrench_to_joint(q, w, off), want)
    w = np.r_[[1.0] * 3, [0.5] * 3, [1.0] * 3, [0.5] * 3]
    for bad in (np.nan, np.inf, -np.inf):  # the compiled map and the plain one agree (or both raise)
        q = np.full(N, 0.2)
        q[1] = bad
        try:
            want = np.array(jt_tip_wrench(q, [1.0] * 6, [0.5] * 6, 0.05))
        except ValueError:
            with pytest.raises(ValueError):
                wrench_to_joint(q, w, 0.05)
        else:
            assert _same_bits(wrench_to_joint(q, w, 0.05), want)


@pytest.mark.parametrize("method", ["dob", "motion_based", "none"])
def test_the_force_chain_records_the_same_run_on_its_fast_and_plain_routes(method, monkeypatch):
    """In the passive-mode Diagram (real plant, hand, supervisor): every logged signal of a run
    through the systems' fast paths equals, bit for bit, the run through the readable laws."""
    from iras_drake.config import from_dict
    from iras_drake.diagram import build_diagram
    from iras_drake.scenario import Scenario

    sc = from_dict(Scenario, {
        "name": f"fast_plain_{method}", "mode": {"kind": "passive", "trajectory": {"source": "builtin"}},
        "hand": {"mode": "intent", "stiffness": 150.0, "damping": 2.0}, "logging": {"rate_hz": 1000.0},
        "force_control": {"kpf": 1.5, "kvf": 0.02, "desired_force_n": [0, 0, 0, -2.0, 0, 0.5, 0, 0, 0, 0]},
        "compensation": {"method": method}})
    built = build_diagram(sc)

    def run() -> dict:
        ctx = built.simulate(0.4).get_context()
        return {k: np.array(log.FindLog(ctx).data()) for k, log in built.loggers.items()}

    law_plain = _counted(monkeypatch, ForceControlLaw, "_step_into_plain")
    comp_plain = _counted(monkeypatch, FrictionCompensator, "_shadow_copy")
    fast = run()
    assert law_plain[0] <= 2 and comp_plain[0] <= 2  # the first samples only: the rest went fast
    monkeypatch.setattr(ForceControlLaw, "step_into", ForceControlLaw._step_into_plain)
    for cls in (MotionBasedCompensator, DisturbanceObserverCompensator):
        monkeypatch.setattr(cls, "step_into", FrictionCompensator.step_into)
    plain = run()
    assert fast.keys() == plain.keys() and "haptic_force_measured" in fast
    for k in fast:
        assert fast[k].shape == plain[k].shape and fast[k].shape[1] > 300, k
        assert _same_bits(fast[k], plain[k]), k
    assert np.count_nonzero(fast["haptic_force_measured"]) > 0


def test_the_intention_aware_cues_step_into_is_its_three_calls_bit_for_bit():
    """``IntentAwareCueLaw.step_into`` (only the picked subtask's law restored and written back)
    against ``set_state(x); step(...); get_state()`` on a sequence whose posterior switches between
    subtasks, drops below the confidence, turns NaN and names a subtask without a path, with tips
    that stray, come back and turn NaN: the same forces, active subtask, deviation and state
    vector, bit for bit."""
    from iras_drake.control.config import HapticCueConfig
    from iras_drake.control.haptic_cue import ReferencePath
    from iras_drake.control.intent_cue import IntentAwareCueLaw

    rng = np.random.default_rng(23)
    cfg = HapticCueConfig(period_s=0.02)
    t = np.linspace(0.0, 4.0, 201)
    paths = {k: ReferencePath(t, np.cumsum(rng.normal(0, 0.002, (t.size, 2, 3)), axis=0)) for k in (0, 1, 3)}
    fast, plain = IntentAwareCueLaw(cfg, paths, 4, 0.6), IntentAwareCueLaw(cfg, paths, 4, 0.6)
    x = plain.get_state()
    picked = set()
    for i in range(400):
        post = rng.dirichlet(np.full(4, 0.3))
        if i % 17 == 0:
            post[:] = np.nan
        k = int(np.argmax(post))
        picked.add(k if post[k] >= 0.6 else -1)
        spread = 0.004 if i % 50 < 25 else 0.02  # on the path, then astray
        tips = paths[0].points[min(i // 2, t.size - 1)] + rng.normal(0, spread, (2, 3))
        if i % 23 == 0:
            tips[1, 2] = np.nan
        out = np.full_like(x, 7.0)
        f_fast = fast.step_into(x, out, 0.02 * i, tips, post)
        plain.set_state(x)
        f_plain = plain.step(0.02 * i, tips, post)
        want = plain.get_state()
        assert _same_bits(f_fast, f_plain) and _same_bits(out, want), i
        assert fast.active == plain.active and _same_bits(fast.deviation, plain.deviation)
        x = out
    assert {-1, 0, 1, 2, 3} <= picked  # no law, each law and a subtask without a path
    assert np.abs(x).max() > 0.1  # the laws moved along their paths and pushed
