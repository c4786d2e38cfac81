"""Recognition on any dataset: metrics by hand, folds of whole trials, selection inside training,
repeatable fits, the causal variant, bad input and the command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from iras_drake.cli import main
from iras_drake.data.cohorts import jigsaws_like as J
from iras_drake.errors import DatasetError
from iras_drake.recognition import metrics as M
from iras_drake.recognition.online import CausalRecognizer
from iras_drake.recognition.protocol import Fold, label_streams, load_source, make_folds, run_fold
from iras_drake.recognition.segmental import RecTrial, SegmentalConfig, SegmentalRecognizer

A, B, C = 0, 1, 2


# --- metrics, counted by hand -------------------------------------------------------------------


def test_frame_accuracy_counted_by_hand():
    truth = np.array([-1, 0, 0, 1, 1, 1, -1])
    pred = np.array([0, 0, 1, 1, -1, 1, 2])
    # labelled frames 1..5: 0=0 yes, 1=0 no, 1=1 yes, -1 (unrecognised) no, 1=1 yes -> 3 of 5
    assert M.frame_counts(pred, truth) == (3, 5)
    assert M.frame_accuracy(pred, truth) == pytest.approx(0.6)
    other = (np.array([2, 2, 2]), np.array([2, 0, -1]))  # 1 of 2 labelled
    assert M.pooled_accuracy([(pred, truth), other]) == pytest.approx(4 / 7)
    rows = [M.trial_figures(pred, truth, 2), M.trial_figures(*other, 2)]
    assert M.summarise(rows)["frame_accuracy"] == pytest.approx(4 / 7)
    conf = M.confusion(pred, truth, 3)
    assert conf.shape == (3, 4) and conf[1, 3] == 1 and conf[0, 0] == 1 and conf[0, 1] == 1
    assert conf.sum() == 5


def test_edit_score_by_hand():
    truth = np.array([A, A, B, B, C])
    pred = np.array([A, B, B, A, C])  # segments ABAC vs ABC: one deletion
    assert M.edit_score(pred, truth) == pytest.approx(75.0)
    assert M.edit_score(truth, truth) == 100.0
    # unlabelled frames are left out before segmenting
    assert M.edit_score(np.array([C, A, A, B, C]), np.array([-1, A, A, B, -1])) == 100.0


def test_f1_at_k_by_hand():
    truth = np.array([A] * 4 + [B] * 6)
    pred = np.array([A] * 1 + [B] * 9)  # A IoU 1/4, B IoU 6/9
    assert M.f1_at(pred, truth, 10) == pytest.approx(100.0)
    assert M.f1_at(pred, truth, 25) == pytest.approx(100.0)
    assert M.f1_at(pred, truth, 50) == pytest.approx(50.0)  # tp 1, fp 1, fn 1
    over = np.array([A] * 4 + [B] * 2 + [A] + [B] * 3)
    # A(0-4) IoU 1 tp; B(4-6) IoU 1/3; A(6-7) no overlap fp; B(7-10) IoU 1/2
    assert M.f1_at(over, truth, 10) == pytest.approx(100 * 2 * 0.5 * 1 / 1.5)  # tp 2 fp 2 fn 0
    assert M.f1_at(over, truth, 50) == pytest.approx(100 * 2 * 0.5 * 1 / 1.5)  # B(7-10) matches instead
    assert M.edit_score(over, truth) == pytest.approx(50.0)


def test_window_purity_rate_is_only_pure_windows():
    truth = np.array([0, 0, 0, 1, 1, 1])
    pred = np.array([0, 0, 1, 1, 0, 1])
    # width 2: pure windows end at 1, 2, 4, 5 -> pred 0,1,0,1 vs 0,0,1,1 -> 2 of 4
    assert M.window_purity_rate(pred, truth, 2) == pytest.approx(0.5)


# --- folds of whole trials ----------------------------------------------------------------------


def _toy(subjects="BCDE", per=3):
    out = []
    for s in subjects:
        for k in range(1, per + 1):
            out.append(RecTrial(f"T_{s}{k:03d}", s, k, "t", 30.0, np.zeros((5, 2)), np.zeros(5, int)))
    return out


def test_louo_never_puts_a_test_subject_into_training():
    ts = _toy()
    folds = make_folds(ts, "louo")
    assert [f.name for f in folds] == ["user B", "user C", "user D", "user E"]
    for f, s in zip(folds, "BCDE", strict=True):
        assert {ts[i].subject for i in f.test} == {s}
        assert s not in {ts[i].subject for i in f.train}
        assert sorted(f.train + f.test) == list(range(len(ts)))
        assert f.test == [i for i, t in enumerate(ts) if t.subject == s]


def test_loso_kfold_and_random_split_whole_trials():
    ts = _toy()
    for f in make_folds(ts, "loso"):
        assert len({ts[i].trial_number for i in f.test}) == 1
        assert not {ts[i].trial_number for i in f.test} & {ts[i].trial_number for i in f.train}
    folds = make_folds(ts, "kfold:3", seed=1)
    tests = sorted(i for f in folds for i in f.test)
    assert tests == list(range(len(ts))) and all(not set(f.test) & set(f.train) for f in folds)
    (r,) = make_folds(ts, "random", seed=2)
    assert len(r.test) == round(0.3 * len(ts)) and not set(r.test) & set(r.train)
    with pytest.raises(Exception, match="--split"):
        make_folds(ts, "kfold:1")
    with pytest.raises(Exception, match="--split"):
        make_folds(ts, "lofo")


# --- on the jigsaws_like folder (reduced size) -----------------------------------------------------


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp("jl")
    J.write(root, scale=0.2, trials_per_subject=2)
    trials, notes = load_source(root / "Suturing")
    streams, names, n2 = label_streams(trials, "primitive")
    return root / "Suturing", streams["frame"], names, notes + n2


CFG = SegmentalConfig(emission_weights=(0.06, 0.25, 1.0), inner_folds=2)


def test_streams_are_one_decision_per_frame_and_gaps_are_noted(small):
    _, rt, names, notes = small
    assert len(rt) == 14 and all(t.labels.ndim == 1 for t in rt)
    assert names[0].startswith("G") and any("H002" in n for n in notes) and any("B002" in n for n in notes)


def test_model_selection_never_reads_the_test_fold(small):
    _, rt, names, _ = small
    fold = make_folds(rt, "louo")[2]
    res = run_fold(fold, rt, names, "louo", CFG)
    test = set(res["test_trials"])
    assert not test & set(res["selection_trials"])
    assert all(not test & set(v) for v in res["inner_folds"])
    assert set().union(*map(set, res["inner_folds"])) == set(res["train_trials"])
    # the same choice when the test fold's data and labels are replaced by garbage
    rng = np.random.default_rng(0)
    spoiled = [RecTrial(t.name, t.subject, t.trial_number, t.task, t.rate_hz,
                        rng.normal(size=t.features.shape), rng.permutation(t.labels))
               if i in fold.test else t for i, t in enumerate(rt)]
    res2 = run_fold(fold, spoiled, names, "louo", CFG)
    assert res2["emission_weight"] == res["emission_weight"]
    m1 = SegmentalRecognizer(CFG, names).fit([rt[i] for i in fold.train])
    m2 = SegmentalRecognizer(CFG, names).fit([spoiled[i] for i in fold.train])
    assert m1.notes.inner_scores == m2.notes.inner_scores


def test_same_figures_with_one_and_two_blas_threads(small):
    _, rt, names, _ = small
    fold = make_folds(rt, "louo")[0]
    out = {}
    for n in (1, 2):
        with threadpool_limits(n):
            a = run_fold(fold, rt, names, "louo", CFG)
            b = run_fold(fold, rt, names, "louo", CFG, method="baseline")
        out[n] = (a["frame_accuracy"], a["edit"], a["f1_50"], b["frame_accuracy"])
    assert out[1] == out[2]


def test_causal_variant_online_equals_batch_and_uses_only_the_past(small):
    _, rt, names, _ = small
    cfg = SegmentalConfig(causal=True, emission_weights=(0.5,), inner_folds=2)
    model = SegmentalRecognizer(cfg, names).fit(rt[2:])
    t = rt[0]
    batch = model._decode(model.decoder, model.clf, t, model.notes.emission_weight)  # inner-CV path
    assert np.array_equal(model.predict(t), batch)  # predict steps CausalRecognizer
    est = CausalRecognizer(model, t.rate_hz)
    online = np.array([est.step_features(x) for x in t.features])
    assert np.array_equal(online, batch)
    # changing the future does not change a decision already made
    cut = t.n_frames // 2
    fut = RecTrial(t.name, t.subject, t.trial_number, t.task, t.rate_hz,
                   np.vstack([t.features[:cut], t.features[cut:][::-1]]), t.labels)
    assert np.array_equal(model.predict(fut)[:cut], batch[:cut])


def test_a_label_without_training_data_is_counted_not_a_crash(small):
    _, rt, names, _ = small
    g = names.index("G9") if "G9" in names else len(names) - 1
    # give one test trial a label that no training trial has
    t = rt[0]
    lab = t.labels.copy()
    first = np.flatnonzero(lab >= 0)[:20]
    lab[first] = g
    trials = [RecTrial(t.name, t.subject, t.trial_number, t.task, t.rate_hz, t.features, lab)] + [
        RecTrial(x.name, x.subject, x.trial_number, x.task, x.rate_hz, x.features,
                 np.where(x.labels == g, -1, x.labels)) for x in rt[1:]]
    fold = Fold("user B", [i for i, x in enumerate(trials) if x.subject != t.subject],
                [i for i, x in enumerate(trials) if x.subject == t.subject])
    res = run_fold(fold, trials, names, "louo", CFG)
    assert res["untrained_label_frames"] >= 20 and 0 <= res["frame_accuracy"] < 1


def test_saved_model_predicts_the_same(small, tmp_path):
    _, rt, names, _ = small
    m = SegmentalRecognizer(CFG, names).fit(rt[2:])
    back = SegmentalRecognizer.load(m.save(tmp_path / "m"))
    assert np.array_equal(back.predict(rt[0]), m.predict(rt[0]))


# --- bad input and the command --------------------------------------------------------------------


def test_bad_input_is_one_named_error_before_fitting(small, tmp_path, capsys):
    src, _, _, _ = small
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="no readable trial"):
        load_source(tmp_path / "empty")
    assert main(["recognize", "--dataset", str(src), "--labels", "subtask"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no 'subtask' labels" in err[0]
    import shutil

    bad = tmp_path / "bad" / "Suturing"
    shutil.copytree(src, bad)
    tf = bad / "transcriptions" / "Suturing_C001.txt"
    tf.write_text(tf.read_text() + "99990 99999 G11\n")
    with pytest.raises(DatasetError, match=r"do not match the kinematics length: Suturing_C001\.txt"):
        load_source(bad)


def test_recognize_command_on_a_dataset(small, tmp_path, capsys):
    src, _, _, _ = small
    out = tmp_path / "model"
    assert main(["recognize", "--dataset", str(src), "--split", "kfold:2", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    r = res["tasks"]["jigsaws_suturing"]["frame"]
    assert len(r["folds"]) == 2 and 0 < r["pooled"]["frame_accuracy"] <= 1
    assert {"edit", "f1_10", "f1_25", "f1_50", "window_purity_rate"} <= set(r["pooled"])
    conf = json.loads((tmp_path / "model.confusion.json").read_text())
    assert np.sum(conf["counts"]) == r["pooled"]["labelled_frames"]
    assert SegmentalRecognizer.load(tmp_path / "model.npz").label_names == tuple(r["labels"])


def test_recognition_study_takes_a_dataset_and_checks_its_labels_first(small, capsys):
    src, _, _, _ = small
    assert main(["recognition-study", "window", "--dataset", str(src), "--n-jobs", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs subtask labels" in err[0]


def test_per_arm_labels_give_one_stream_per_arm_and_louo_needs_two_users(tmp_path):
    from iras_drake.data import synthetic as S

    trials = S.cohort("tissue_division")[:3]
    streams, names, notes = label_streams(trials, "primitive")
    assert set(streams) == {"left", "right"} and not notes
    t = trials[0]
    want = [names.index(t.meta.primitive_names[i]) if i >= 0 else -1 for i in t.primitive[:, 0]]
    assert np.array_equal(streams["left"][0].labels, np.array(want))
    with pytest.raises(DatasetError, match="at least 2 users"):
        make_folds(streams["left"], "louo")
