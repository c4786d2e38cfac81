"""Recognition maths against references: hmmlearn's score, a hand DFT, batch vs online recursions."""

import numpy as np
import pytest
from hmmlearn.hmm import GMMHMM, GaussianHMM

from iras_drake.recognition import features as F
from iras_drake.recognition.hmm import HmmBank, HmmParams, fit_hmm, window_loglik
from iras_drake.recognition.online import OnlineBank, log_emission_frame


def _known_gaussian_hmm(seed=0, d=4):
    rng = np.random.default_rng(seed)
    h = GaussianHMM(n_components=3, covariance_type="full", init_params="", params="")
    h.n_features = d
    h.startprob_ = np.array([0.6, 0.3, 0.1])
    h.transmat_ = np.array([[0.8, 0.15, 0.05], [0.1, 0.8, 0.1], [0.2, 0.1, 0.7]])
    h.means_ = rng.normal(scale=3, size=(3, d))
    a = rng.normal(size=(3, d, d))
    h.covars_ = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(d)
    return h


def test_forward_recursion_equals_hmmlearn_score_gaussian():
    h = _known_gaussian_hmm()
    x, _ = h.sample(400, random_state=1)
    bank = HmmBank([HmmParams.from_hmmlearn(h)])
    assert bank.score(x)[0] == pytest.approx(h.score(x), rel=1e-9, abs=1e-9)


def test_forward_recursion_equals_hmmlearn_score_gmm_fitted():
    h = _known_gaussian_hmm(2, d=3)
    x, _ = h.sample(600, random_state=3)
    g = GMMHMM(n_components=2, n_mix=2, covariance_type="diag", n_iter=5, random_state=0).fit(x)
    bank = HmmBank([HmmParams.from_hmmlearn(g)])
    for seg in (x[:50], x[100:400]):
        assert bank.score(seg)[0] == pytest.approx(g.score(seg), rel=1e-9, abs=1e-9)


def test_window_loglik_equals_hmmlearn_on_each_window_and_online_equals_batch():
    hs = [_known_gaussian_hmm(s) for s in range(3)]
    x, _ = hs[0].sample(120, random_state=5)
    bank = HmmBank([HmmParams.from_hmmlearn(h) for h in hs])
    lb = bank.log_emission(x)
    w = 15
    ends = np.arange(w - 1, len(x))
    batch = window_loglik(lb, bank.pi, bank.A, w, ends)
    for e in (w - 1, 60, len(x) - 1):
        ref = [h.score(x[e - w + 1:e + 1]) for h in hs]
        np.testing.assert_allclose(batch[e - w + 1], ref, rtol=1e-9)
    ob = OnlineBank(bank.pi, bank.A, w)
    online = []
    for t in range(len(x)):
        s = ob.step(log_emission_frame(bank, x[t]))
        assert (s is None) == (t < w - 1)
        if s is not None:
            online.append(s)
    np.testing.assert_allclose(np.array(online), batch, rtol=1e-10, atol=1e-9)


def test_fit_hmm_reports_iteration_cap_and_repairs_degenerate_covariance():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 3))
    x[:, 2] = 1.0  # a constant column: degenerate covariance
    params, rep = fit_hmm([x], 2, 1, "full", n_iter=2, tol_per_frame=1e-12, min_covar=1e-3)
    assert not rep.converged and "iteration cap" in rep.reason
    assert np.linalg.eigvalsh(params.covars).min() >= 1e-3 * (1 - 1e-9)


def test_psd_matches_hand_dft_of_hamming_window():
    rng = np.random.default_rng(1)
    sig = rng.normal(size=16)
    k = 16
    n = np.arange(k)
    h = 0.54 - 0.46 * np.cos(2 * np.pi * n / (k - 1))
    z = np.array([np.sum(h * sig * np.exp(-2j * np.pi * i * n / k)) for i in range(k)])
    hss = k * np.sum(h ** 2)
    ref = [abs(z[0]) / hss] + [(abs(z[i]) + abs(z[k - i])) / hss for i in range(1, 8)] + [abs(z[8]) / hss]
    np.testing.assert_allclose(F.psd_bins(sig), ref, rtol=1e-12)
    # the sliding version: row t uses samples t-15..t (edge padded at the start)
    x = rng.normal(size=(40, 2))
    out = F.sliding_psd(x)
    assert out.shape == (40, 18)
    np.testing.assert_allclose(out[30, :9], F.psd_bins(x[15:31, 0]), rtol=1e-12)
    np.testing.assert_allclose(out[30, 9:], F.psd_bins(x[15:31, 1]), rtol=1e-12)


def test_spatial_features_are_causal_differences():
    p = np.cumsum(np.arange(12.0)).reshape(6, 2)  # (N, F)
    o = F.spatial_features(p, rate_hz=10.0)
    assert o.shape == (6, 6)
    np.testing.assert_allclose(o[3, 2:4], (p[3] - p[2]) * 10)
    np.testing.assert_allclose(o[3, 4:6], ((p[3] - p[2]) - (p[2] - p[1])) * 100)
    assert np.all(o[0, 2:] == 0) and np.all(o[1, 4:] == 0)


def test_quaternion_axes_match_kinematics():
    from iras_drake.data.synthetic import rotation_to_quaternion
    from iras_drake.trainer.kinematics import tip_pose_world

    q = np.array([[0.2, -0.3, 0.7, 0.12, 0.3, -0.1, 0.25, -1.0, 0.1, 0.5]])
    t = tip_pose_world(q)[0]
    for a in range(2):
        xa, za = F.quat_to_axes(rotation_to_quaternion(t[a, :3, :3]))
        np.testing.assert_allclose(xa, t[a, :3, 0], atol=1e-12)
        np.testing.assert_allclose(za, t[a, :3, 2], atol=1e-12)


def test_normaliser_refuses_zero_variance_naming_the_feature():
    x = np.random.default_rng(0).normal(size=(50, 3))
    x[:, 1] = 4.0
    with pytest.raises(ValueError, match="'b'.*zero variance"):
        F.Normaliser.fit(x, ("a", "b", "c"))


def test_bank_refuses_mismatched_dimension():
    bank = HmmBank([HmmParams.from_hmmlearn(_known_gaussian_hmm())])
    with pytest.raises(ValueError, match="dimension 5 does not match the model's 4"):
        bank.log_emission(np.zeros((10, 5)))


def test_the_online_estimator_s_one_frame_features_equal_the_batch_features():
    """The per-frame position features (one compiled call after numpy's sines and cosines) equal
    :func:`position_features_from_joints` of that frame, value for value, over random poses, at
    zero angles and across the joints' whole range."""
    from iras_drake.recognition.features import position_features_from_joints, position_features_one

    rng = np.random.default_rng(7)
    organ = np.array([0.01, -0.02, -0.15])
    q = rng.uniform(-1.5, 1.5, (4000, 10))
    q[:, [3, 8]] = rng.uniform(0.02, 0.3, (4000, 2))
    q[::50, rng.integers(0, 10)] = 0.0
    q[1::50] = 0.0
    for frame in q:
        want = position_features_from_joints(frame[None], organ)[0]
        assert np.array_equal(position_features_one(frame, organ), want), frame
