"""The one hmmlearn wrapper: guards, quiet fitting, repeatable results, the saved form."""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from iras_drake.errors import ModelError
from iras_drake.recognition.hmm import (
    FitTally,
    GuardPolicy,
    HmmBank,
    fit_hmm,
    load_hmms,
    save_hmms,
)


def _degenerate(seed=0, n=60):
    """Frames on 4 exact points, one constant dimension: K-means and EM both struggle."""
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(4, 6))
    x = base[rng.integers(0, 4, size=n)]
    x[:, 5] = 0.0
    return x


def _two_regimes(seed=0, n=400):
    rng = np.random.default_rng(seed)
    a = rng.normal(0.0, 1.0, size=(n // 2, 3))
    b = rng.normal(3.0, 0.5, size=(n // 2, 3))
    return [np.concatenate([a[:100], b[:100]]), np.concatenate([b[100:], a[100:]])]


def test_degenerate_data_fits_quietly_with_pd_covariances(capfd):
    tally = FitTally()
    params, rep = fit_hmm([_degenerate()], 5, covariance_type="full", min_covar=1e-12, n_iter=20,
                          seed=3, name="degenerate", tally=tally)
    out, err = capfd.readouterr()
    assert out == "" and err == "", "hmmlearn/sklearn warnings must be collected, not printed"
    np.linalg.cholesky(params.covars)  # positive definite after the guards
    assert np.all(np.linalg.eigvalsh(params.covars) >= 1e-12 * 0.999)
    assert np.allclose(params.transmat.sum(1), 1) and np.isclose(params.startprob.sum(), 1)
    assert rep.warnings, "the K-means duplicate-point warning is kept in the report"
    assert tally.fits == 1 and tally.messages
    line = tally.summary()
    assert "1 HMM fits" in line and "\n" not in line


def test_guard_policy_floor_is_the_covariance_eigenvalue_floor():
    floor = 0.5
    params, rep = fit_hmm([_degenerate(1)], 3, policy=GuardPolicy(min_covar=floor, n_iter=5), seed=0)
    assert np.linalg.eigvalsh(params.covars).min() >= floor * (1 - 1e-9)
    assert rep.n_frames == 60 and rep.attempts >= 1


def test_iteration_cap_is_reported_not_raised():
    _, rep = fit_hmm(_two_regimes(), 2, n_iter=1, tol_per_frame=1e-12, seed=0)
    assert not rep.converged and "iteration cap" in rep.reason


def test_same_parameters_with_one_and_two_blas_threads():
    seqs = _two_regimes(2)
    with threadpool_limits(1):
        p1, _ = fit_hmm(seqs, 3, seed=5)
    with threadpool_limits(2):
        p2, _ = fit_hmm(seqs, 3, seed=5)
    for k in ("startprob", "transmat", "means", "covars"):
        assert np.array_equal(getattr(p1, k), getattr(p2, k)), k


def test_bad_input_is_a_model_error():
    with pytest.raises(ModelError, match="cannot fit"):
        fit_hmm([np.zeros((3, 2))], 3)
    bad = np.ones((20, 2))
    bad[4, 1] = np.nan
    with pytest.raises(ModelError, match="NaN"):
        fit_hmm([bad], 2)
    with pytest.raises(ModelError, match="covariance_type"):
        fit_hmm(_two_regimes(), 2, covariance_type="tied")


def test_saved_form_round_trips_without_pickle(tmp_path):
    p, _ = fit_hmm(_two_regimes(), 2, seed=0)
    q, _ = fit_hmm(_two_regimes(1), 3, n_mix=2, covariance_type="diag", seed=0)
    path = save_hmms(tmp_path / "set", {"a": p, "b": q}, info={"features": ["x", "y", "z"]},
                     arrays={"mean": np.arange(3.0)})
    hmms, info, arrays = load_hmms(path)
    assert info == {"features": ["x", "y", "z"]} and np.array_equal(arrays["mean"], np.arange(3.0))
    x = _two_regimes(4)[0]
    assert hmms["a"].score(x) == pytest.approx(p.score(x), abs=1e-9)
    assert HmmBank([hmms["b"]]).score(x)[0] == pytest.approx(q.score(x), abs=1e-9)
    # the score equals hmmlearn's own forward algorithm on the same parameters
    assert p.score(x) == pytest.approx(p.to_hmmlearn().score(x), rel=1e-9)
    np.savez(tmp_path / "other.npz", x=np.zeros(2))
    with pytest.raises(ModelError, match="HMM set"):
        load_hmms(tmp_path / "other.npz")
