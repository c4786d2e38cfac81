"""Motion metrics against hand-computed values; t-tests, AUC and Spearman against scipy/sklearn."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sst

from iras_drake.data.trial import Event, Trial, TrialMeta
from iras_drake.evaluation import metrics as M
from iras_drake.evaluation.stats import auc, group_table, mean_sd, spearman, t_test


def make_trial(tips_left, tips_right, time, subtask=None, events=(), footswitch=None) -> Trial:
    """A trial whose tips follow the given world positions (m); joints and forces are zero."""
    tl, tr = np.asarray(tips_left, float), np.asarray(tips_right, float)
    n = len(time)
    cp = np.zeros((n, 2, 7))
    cp[:, 0, :3], cp[:, 1, :3] = tl, tr
    cp[:, :, 3] = 1.0
    meta = TrialMeta("s", "novice", "cholecystectomy", 0, 10.0, ("a", "b"))
    return Trial(
        np.asarray(time, float),
        np.zeros((n, 10)),
        np.zeros((n, 10)),
        cp,
        np.zeros((n, 2, 6)),
        np.zeros(n, bool) if footswitch is None else np.asarray(footswitch, bool),
        np.zeros((n, 2), int),
        meta,
        subtask=None if subtask is None else np.asarray(subtask),
        events=list(events),
    )


@pytest.fixture()
def square():
    """Left tip walks the corners of a 3 cm x 4 cm rectangle in 1 s steps, then waits 2 s; the right
    tip stays still. Subtask 0 covers the first three frames, subtask 1 the rest."""
    left = [(0, 0, 0), (0.03, 0, 0), (0.03, 0.04, 0), (0, 0.04, 0), (0, 0.04, 0), (0, 0.04, 0)]
    right = [(0.1, 0, 0)] * 6
    t = [0, 1, 2, 3, 4, 5]
    sub = [0, 0, 0, 1, 1, 1]
    ev = [Event(0.5, "bleeding"), Event(3.5, "bleeding"), Event(4.2, "cautery")]
    return make_trial(left, right, t, sub, ev)


def test_path_length_time_and_speeds_hand_computed(square):
    assert M.task_time(square) == pytest.approx(5.0)
    assert M.path_length(square, "left") == pytest.approx(0.03 + 0.04 + 0.03)
    assert M.path_length(square, "right") == pytest.approx(0.0)
    assert M.mean_tip_speed(square, "left") == pytest.approx(0.10 / 5.0)
    assert M.peak_tip_speed(square, 0) == pytest.approx(0.04)
    assert M.economy_of_motion(square) == pytest.approx(0.10)


def test_per_subtask_metrics_skip_the_jump_between_subtasks(square):
    # subtask 0: frames 0-2 -> steps 0-1, 1-2 ; subtask 1: frames 3-5 -> steps 3-4, 4-5 (the 2->3 step
    # belongs to neither)
    assert M.path_length(square, "left", 0) == pytest.approx(0.07)
    assert M.path_length(square, "left", 1) == pytest.approx(0.0)
    assert M.task_time(square, 0) == pytest.approx(2.0)
    assert M.task_time(square, 1) == pytest.approx(2.0)


def test_idle_time_counts_slow_steps(square):
    # left is idle in the last two 1-s steps; right is idle always; both idle: the last two
    assert M.idle_time(square, "left") == pytest.approx(2.0)
    assert M.idle_time(square, "right") == pytest.approx(5.0)
    assert M.idle_time(square) == pytest.approx(2.0)
    assert M.idle_time(square, "left", idle_speed=0.035) == pytest.approx(4.0)  # 0.03 m/s steps too


def test_events_counted_by_kind_and_subtask(square):
    assert M.event_counts(square) == {"bleeding": 2, "cautery": 1}
    assert M.bleeding_events(square, 0) == 1
    assert M.event_counts(square, 1) == {"bleeding": 1, "cautery": 1}


def test_jerk_of_a_cubic_is_constant():
    # x(t) = c t^3 -> jerk 6c everywhere, on uneven sampling too
    c = 0.02
    t = np.cumsum(np.r_[0.0, np.full(40, 0.05)])
    x = c * t**3
    tips = np.stack([x, np.zeros_like(x), np.zeros_like(x)], 1)
    tr = make_trial(tips, tips * 0 + 0.1, t)
    assert M.rms_jerk(tr, "left") == pytest.approx(6 * c, rel=1e-6)
    # dimensionless jerk: sqrt(T^5 / L^2 * integral (6c)^2 dt) over the frames where jerk is defined
    T, L = t[-1] - t[0], c * t[-1] ** 3
    j, dt = M._jerk(tr, "left", None)
    expected = np.sqrt(T**5 / L**2 * (6 * c) ** 2 * dt.sum())
    assert M.dimensionless_jerk(tr, "left") == pytest.approx(expected, rel=1e-6)
    # a smoother (straight, min-jerk-like) motion scores lower than a jerky one of the same length
    rng = np.random.default_rng(0)
    noisy = tips + rng.normal(0, 1e-4, tips.shape)
    assert M.rms_jerk(make_trial(noisy, tips, t), "left") > M.rms_jerk(tr, "left")


def test_trial_metrics_has_every_metric_with_units(square):
    m = M.trial_metrics(square)
    assert list(m) == list(M.METRIC_UNITS)
    assert m["bleeding_events"] == 2


def test_bad_tool_and_missing_labels_are_named():
    tr = make_trial([(0, 0, 0)] * 3, [(0, 0, 0)] * 3, [0, 1, 2])
    with pytest.raises(ValueError, match="tool = 'middle'"):
        M.path_length(tr, "middle")
    with pytest.raises(ValueError, match="subtask = 1"):
        M.path_length(tr, "left", 1)


@pytest.mark.parametrize("welch", [True, False])
def test_t_test_matches_scipy(welch):
    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, 9), rng.normal(0.8, 2.5, 14)
    mine = t_test(a, b, welch=welch)
    ref = sst.ttest_ind(a, b, equal_var=not welch)
    assert mine.t == pytest.approx(ref.statistic, rel=1e-10)
    assert mine.p == pytest.approx(ref.pvalue, rel=1e-8)
    if not welch:
        assert mine.dof == 9 + 14 - 2


def test_t_test_needs_two_values_per_group():
    with pytest.raises(ValueError, match="at least 2"):
        t_test([1.0], [1.0, 2.0])


def test_auc_and_spearman_match_references():
    from sklearn.metrics import roc_auc_score

    rng = np.random.default_rng(5)
    pos, neg = rng.normal(1, 1, 30), rng.normal(0, 1, 40)
    pos[:3] = neg[:3]  # ties
    y = np.r_[np.ones(30), np.zeros(40)]
    assert auc(pos, neg) == pytest.approx(roc_auc_score(y, np.r_[pos, neg]))
    x, z = rng.normal(size=25), rng.normal(size=25)
    assert spearman(x, z) == pytest.approx(sst.spearmanr(x, z).statistic)


def test_group_table_and_mean_sd():
    m, s = mean_sd([1.0, 2.0, 3.0, 4.0])
    assert (m, s) == pytest.approx((2.5, np.std([1, 2, 3, 4], ddof=1)))
    tab = group_table({"time": {"A": [1.0, 2.0, 3.0], "B": [4.0, 5.0, 7.0]}}, "A", "B")
    assert tab["time"]["A"] == pytest.approx((2.0, 1.0))
    assert tab["time"]["test"]["p"] == pytest.approx(
        sst.ttest_ind([1, 2, 3], [4, 5, 7], equal_var=False).pvalue
    )
