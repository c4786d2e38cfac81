"""Sweeps: the Dask run equals the local joblib run; the study command writes a table and a plot."""

import json

import numpy as np
import pytest
from hmmlearn.hmm import GaussianHMM

from iras_drake.recognition.stacked import RecognitionConfig
from iras_drake.recognition.study import subtask_job, sweep


def _obs(seed):
    """O_sub-like sequences from two known HMMs (labels 0, 1 alternate in each trial)."""
    rng = np.random.default_rng(seed)
    models = []
    for k in range(2):
        h = GaussianHMM(n_components=2, covariance_type="diag", init_params="", params="")
        h.n_features = 3
        h.startprob_ = np.array([0.5, 0.5])
        h.transmat_ = np.array([[0.9, 0.1], [0.1, 0.9]])
        h.means_ = rng.normal(scale=1.5, size=(2, 3)) + 2 * k
        h.covars_ = np.ones((2, 3))
        models.append(h)
    obs, labs = [], []
    for i in range(6):
        parts, lab = [], []
        for k in (0, 1, 0):
            x, _ = models[k].sample(60, random_state=seed * 100 + i * 10 + k)
            parts.append(x)
            lab.append(np.full(60, k))
        obs.append(np.concatenate(parts))
        labs.append(np.concatenate(lab))
    return obs, labs


@pytest.fixture(scope="module")
def jobs():
    otr, ltr = _obs(1)
    ote, lte = _obs(2)
    cfg = RecognitionConfig(subtask_window=60, subtask_stride=3, n_iter=5, min_covar=1e-2)
    return [(otr, ltr, ote, lte, s, m, cfg) for s in (2, 3) for m in (1, 2)]


def test_subtask_layer_recognises_known_hmms(jobs):
    r = subtask_job(*jobs[0])
    assert r["mean"] > 0.9  # chance 0.5


def test_dask_local_cluster_equals_local_run(jobs, capsys):
    from distributed import Client, LocalCluster

    local = sweep(subtask_job, jobs, n_jobs=1, label="local")
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None)
    try:
        with Client(cluster) as client:
            remote = sweep(subtask_job, jobs, scheduler=client.scheduler.address, label="dask")
    finally:
        cluster.close()
    assert remote == local
    assert "dask 4/4" in capsys.readouterr().err  # progress shown


def test_joblib_two_processes_equal_serial(jobs):
    assert sweep(subtask_job, jobs[:2], n_jobs=2, progress=False) == sweep(subtask_job, jobs[:2], n_jobs=1,
                                                                          progress=False)


def test_study_command_writes_table_and_plot(tmp_path, capsys):
    from iras_drake.cli import main

    rc = main(["recognition-study", "window", "--max-trials", "8", "--train", "5", "--n-hmms", "3",
               "--values", "100,300", "--subtask-states", "3", "--subtask-mix", "2", "--n-iter", "4",
               "--n-jobs", "1", "--out", str(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [r["window"] for r in out["rows"]] == [100, 300]
    assert all(0.0 <= r["mean"] <= 1.0 for r in out["rows"])
    for ext in ("csv", "json", "png"):
        assert (tmp_path / f"window_spatial_k3.{ext}").stat().st_size > 0


def test_recognize_command_saves_a_loadable_model(tmp_path, capsys):
    from iras_drake.cli import main
    from iras_drake.recognition.stacked import StackedHMM

    rc = main(["recognize", "--max-trials", "6", "--train", "4", "--n-hmms", "3", "--subtask-states", "3",
               "--subtask-mix", "2", "--window", "120", "--out", str(tmp_path / "m"), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["n_test"] == 2 and 0.0 <= out["primitive_rate"]["left"]["mean"] <= 1.0
    model = StackedHMM.load(tmp_path / "m.json")
    assert len(model.primitive_layer.labels[0]) == 3
