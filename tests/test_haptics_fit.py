"""Friction identification (3.4.2): eq 3.17 fit, statistics and the one-axis experiment."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from sklearn.metrics import r2_score

from iras_drake.config import ConfigError
from iras_drake.control.friction_compensation import DisturbanceObserverCompensator, MotionBasedCompensator
from iras_drake.control.friction_stroke import AxisModel, simulate_axis
from iras_drake.trainer.friction import PITCH_THESIS, YAW_THESIS, StribeckParams
from iras_drake.trainer.friction_id import (
    BinnedSurface,
    FrictionSamples,
    bin_samples,
    fit_eq317,
    load_fit_params,
    max_residual,
    rms_vs_truth,
    save_fit_params,
    stroke_speeds,
    surface_volume,
    volume_reduction_pct,
)

LEVELS = np.array([1.0, 4.0, 7.0])


def _synthetic(truth: StribeckParams, n=3000, noise=0.05, seed=0) -> FrictionSamples:
    rng = np.random.default_rng(seed)
    v = rng.uniform(0.001, 0.125, n)
    f = rng.integers(1, 8, n).astype(float)
    p = truth
    fs = p.a2 * f**2 + p.a1 * f + p.a0
    y = p.mu_e * f + (fs - p.mu_e * f) * np.exp(-((v / p.v_s) ** 2)) + rng.normal(0, noise, n)
    return FrictionSamples(v, f, y, (f - 1).astype(int), np.zeros(n, int))


def test_fit_recovers_generator_parameters_and_table_3_3_statistics():
    s = _synthetic(YAW_THESIS, noise=0.05)
    fit = fit_eq317(s)
    for name, tol in (("mu_e", 0.01), ("a2", 0.005), ("a1", 0.03), ("a0", 0.05), ("v_s", 0.001)):
        assert getattr(fit.params, name) == pytest.approx(getattr(YAW_THESIS, name), abs=tol), name
    pred = fit.params
    yhat = (pred.mu_e * s.f_des + (pred.a2 * s.f_des**2 + pred.a1 * s.f_des + pred.a0 - pred.mu_e * s.f_des)
            * np.exp(-((s.v / pred.v_s) ** 2)))
    assert fit.r2 == pytest.approx(r2_score(s.friction, yhat), abs=1e-9)
    n, p = s.v.size, 5
    assert fit.adj_r2 == pytest.approx(1 - (1 - fit.r2) * (n - 1) / (n - p - 1), abs=1e-12)
    assert fit.rmse == pytest.approx(np.sqrt(np.sum((yhat - s.friction) ** 2) / (n - p)), rel=1e-9)
    assert fit.rmse == pytest.approx(0.05, rel=0.1)  # the generator's noise


def test_fit_with_fixed_stribeck_velocity_keeps_it():
    fit = fit_eq317(_synthetic(PITCH_THESIS), fit_v_s=False, v_s0=0.02)
    assert fit.params.v_s == 0.02 and fit.n_params == 4


def test_fit_refuses_too_few_samples():
    s = _synthetic(PITCH_THESIS, n=5)
    with pytest.raises(ConfigError, match="friction samples"):
        fit_eq317(s)


def test_volume_and_reduction_by_hand():
    v = np.array([0.0025, 0.0075])
    a = BinnedSurface(np.array([1.0, 2.0]), v, np.array([[1.0, 2.0], [3.0, 4.0]]), np.zeros((2, 2)),
                      np.ones((2, 2), int))
    b = dataclasses.replace(a, mean=np.array([[0.5, -1.0], [0.0, np.nan]]))
    assert surface_volume(a) == pytest.approx(10.0 * 0.005 * 1.0)
    # on the bins both filled: base 1+2+3 = 6, other 0.5+1+0 = 1.5 -> 75 %
    assert volume_reduction_pct(a, b) == pytest.approx(75.0)
    assert max_residual(b) == 1.0


def test_binning_by_hand():
    s = FrictionSamples(np.array([0.001, 0.002, 0.006, 0.2]), np.ones(4), np.array([1.0, 3.0, 5.0, 9.0]),
                        np.zeros(4, int), np.zeros(4, int))
    b = bin_samples(s, [1.0], 0.005, 0.01)
    np.testing.assert_allclose(b.mean, [[2.0, 5.0]])
    np.testing.assert_allclose(b.std, [[1.0, 0.0]])
    np.testing.assert_array_equal(b.count, [[2, 1]])


def test_fit_params_file_round_trip_and_schema_check(tmp_path):
    fit = fit_eq317(_synthetic(PITCH_THESIS))
    path = tmp_path / "fit.json"
    save_fit_params(path, {"pitch": fit})
    back = load_fit_params(path)
    assert back["pitch"] == fit.params
    doc = json.loads(path.read_text())
    doc["schema_version"] = 99
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="schema_version"):
        load_fit_params(path)


@pytest.fixture(scope="module")
def one_axis_runs():
    """The 3.4.2 experiment on the one-axis model: 3 levels x 20 repetitions, each method."""
    truth = PITCH_THESIS
    rng = np.random.default_rng(0)
    speeds = stroke_speeds(len(LEVELS), 20, 0.002, 0.125, 0.1, rng)
    model = AxisModel(truth)
    base = simulate_axis(model, LEVELS, speeds, None, rng=np.random.default_rng(1))
    fit = fit_eq317(base, v_min=0.002)
    n = speeds.size
    p1 = dataclasses.replace(fit.params, radius_m=1.0)
    out = {"truth": truth, "fit": fit, "none": bin_samples(base, LEVELS, 0.005, 0.125)}
    comps = {
        "motion_based": MotionBasedCompensator([p1] * n, 1e-3, 50.0, 0.002, max_compensation_n=6.0),
        "dob": DisturbanceObserverCompensator(np.ones(n), 1e-3, 20.0, default_inertia=model.mass_kg,
                                              model=MotionBasedCompensator([p1] * n, 1e-3, 50.0, 0.002,
                                                                           from_position=False),
                                              max_compensation_n=6.0),
    }
    for name, comp in comps.items():
        s = simulate_axis(model, LEVELS, speeds, comp, rng=np.random.default_rng(1))
        out[name] = bin_samples(s, LEVELS, 0.005, 0.125)
    return out


def test_identification_recovers_the_plant_friction(one_axis_runs):
    fit = one_axis_runs["fit"]
    assert fit.r2 >= 0.95
    assert rms_vs_truth(fit.params, one_axis_runs["truth"], LEVELS, one_axis_runs["none"].v_centers) <= 0.1


def test_compensation_reduces_the_friction_volume(one_axis_runs):
    base = one_axis_runs["none"]
    for name in ("motion_based", "dob"):
        assert volume_reduction_pct(base, one_axis_runs[name]) >= 80.0, name
    assert max_residual(one_axis_runs["dob"]) <= 0.5
    # the observer does not wait for velocity: less residual at the start of motion (first bin)
    first = np.abs(one_axis_runs["dob"].mean[:, 0]).max()
    assert first < np.abs(one_axis_runs["motion_based"].mean[:, 0]).max()


def test_observer_follows_friction_the_identified_model_does_not_know():
    """Wear: the plant's friction grows 30 % after identification; the fixed model under-compensates,
    the observer measures what is there."""
    nominal = PITCH_THESIS
    worn = nominal.scaled(1.3)
    speeds = stroke_speeds(len(LEVELS), 10, 0.002, 0.125, 0.1, np.random.default_rng(2))
    model = AxisModel(worn)
    n = speeds.size
    p1 = dataclasses.replace(nominal, radius_m=1.0)
    base_samples = simulate_axis(model, LEVELS, speeds, None, rng=np.random.default_rng(3))
    base = bin_samples(base_samples, LEVELS, 0.005, 0.125)
    mb = MotionBasedCompensator([p1] * n, 1e-3, 50.0, 0.002, max_compensation_n=6.0)
    dob = DisturbanceObserverCompensator(np.ones(n), 1e-3, 20.0, default_inertia=model.mass_kg,
                                         model=MotionBasedCompensator([p1] * n, 1e-3, 50.0, 0.002,
                                                                      from_position=False),
                                         max_compensation_n=6.0)
    res = {}
    for name, comp in (("motion_based", mb), ("dob", dob)):
        s = simulate_axis(model, LEVELS, speeds, comp, rng=np.random.default_rng(3))
        res[name] = bin_samples(s, LEVELS, 0.005, 0.125)
    assert volume_reduction_pct(base, res["dob"]) > volume_reduction_pct(base, res["motion_based"])
    assert max_residual(res["dob"]) < 0.5 * max_residual(res["motion_based"])
    assert volume_reduction_pct(base, res["dob"]) >= 80.0
