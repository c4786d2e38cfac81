"""The Dask cohort (``iras cohort``): a real LocalCluster equals the in-process run, and a worker
killed mid-run loses no session and records nothing twice."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

from iras_drake.data.dataset import Dataset
from iras_drake.experiments.cohort import CohortConfig, run_cohort

ARRAYS = ("time", "measured_js", "measured_jv", "measured_cp", "measured_cf", "footswitch", "tool_id",
          "setpoint_js", "subtask", "primitive")


def _cfg(out, n) -> CohortConfig:
    return CohortConfig(out=str(out), trainees=n, seed=3, max_trial_s=0.3, report=False)


def _trials(root) -> dict:
    ds = Dataset(root)
    files = [e["file"] for e in ds.entries]
    assert len(files) == len(set(files))
    return {e["file"]: ds.load(e) for e in ds.entries}


def _assert_same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        for name in ARRAYS:
            x, y = getattr(a[k], name), getattr(b[k], name)
            if x is None or y is None:
                assert x is None and y is None, (k, name)
            else:
                np.testing.assert_array_equal(x, y, err_msg=f"{k} {name}")
        assert a[k].meta.subject == b[k].meta.subject and a[k].meta.extra == b[k].meta.extra


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("cohort_in_process")
    res = run_cohort(_cfg(out, 3), workers=0)
    return res, _trials(res.dataset)


def test_local_cluster_with_two_workers_equals_in_process(in_process, tmp_path):
    ref, ref_trials = in_process
    res = run_cohort(_cfg(tmp_path, 2), workers=2)
    got = _trials(res.dataset)
    assert len(got) == 2 * 3  # two sessions of guided, practice, test
    _assert_same(got, {k: v for k, v in ref_trials.items() if "trainee-002" not in k})
    assert {s["trainee"] for s in res.sessions} == {"trainee_000", "trainee_001"}
    assert all(s["worker_pid"] != os.getpid() for s in res.sessions)  # ran on the workers
    assert [s["skill"] for s in res.sessions] == [s["skill"] for s in ref.sessions[:2]]


def test_worker_killed_mid_run_loses_no_session(in_process, tmp_path):
    _, ref_trials = in_process
    killed: dict = {}

    def killer(client) -> None:
        def watch() -> None:
            pids = client.run(os.getpid)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                busy = {w: ks for w, ks in client.processing().items() if ks}
                if busy:
                    worker = next(iter(busy))
                    time.sleep(0.3)  # let the session get under way (a session takes seconds)
                    keys = client.processing().get(worker)  # what it runs now, not 0.3 s ago
                    if not keys:
                        continue
                    killed.update(pid=pids[worker], keys=[str(k) for k in keys])
                    os.kill(pids[worker], signal.SIGKILL)
                    return
                time.sleep(0.05)

        threading.Thread(target=watch, daemon=True).start()

    res = run_cohort(_cfg(tmp_path, 3), workers=2, on_started=killer)
    assert killed, "no worker was killed"
    got = _trials(res.dataset)
    assert len(got) == 3 * 3
    assert sorted(s["trainee"] for s in res.sessions) == ["trainee_000", "trainee_001", "trainee_002"]
    rerun = [s for s in res.sessions if f"iras-cohort-{s['trainee']}" in killed["keys"]]
    assert rerun and all(s["worker_pid"] != killed["pid"] for s in rerun)  # its session ran again elsewhere
    _assert_same(got, ref_trials)


def test_a_cohort_session_equals_iras_session_for_that_trainee(in_process, tmp_path):
    # The cohort runs every session on its process's one Diagram (a fresh Context per trial);
    # the trials equal those `iras session` records for the same trainee, skill and seed.
    from iras_drake.data.format import load_trial
    from iras_drake.experiments.session import SessionConfig, run_session

    ref, ref_trials = in_process
    spec = ref.sessions[1]  # the second session on the in-process Diagram
    res = run_session(SessionConfig(out=str(tmp_path), trainee=spec["trainee"], trainee_skill=spec["skill"],
                                    seed=spec["seed"], familiarisation=0, cycles=1, tests=1, max_trial_s=0.3,
                                    report=False), progress=lambda m: None)
    got = {f: load_trial(c["file"]) for f, c in zip(spec["files"], res.trials, strict=True)}
    _assert_same(got, {f: ref_trials[f] for f in spec["files"]})


def test_the_cluster_listens_on_free_loopback_ports_not_dask_s_fixed_8787():
    """Another cluster or a user's dashboard on 127.0.0.1:8787: the cohort's scheduler takes a free
    loopback port for its HTTP routes, with or without the dashboard, and warns of nothing."""
    import socket
    import warnings

    from iras_drake.experiments.cohort import local_cluster

    taken = socket.socket()
    try:
        try:
            taken.bind(("127.0.0.1", 8787))
        except OSError:
            pass  # already held by someone else: the same situation
        else:
            taken.listen()
        for dashboard in (False, True):
            with warnings.catch_warnings():
                warnings.simplefilter("error", UserWarning)  # Dask's "Port 8787 is already in use"
                cluster = local_cluster(1, dashboard=dashboard)
            try:
                http = cluster.scheduler.http_server
                assert http.address == "127.0.0.1" and http.port != 8787
                assert cluster.scheduler.address.startswith("tcp://127.0.0.1:")
                if dashboard:
                    assert cluster.dashboard_link.startswith(f"http://127.0.0.1:{http.port}/")
            finally:
                cluster.close()
    finally:
        taken.close()


def test_each_worker_holds_one_session_at_a_time(tmp_path):
    """Five sessions on 2 one-thread workers: once they are submitted, each worker is handed one
    and the other three wait on the scheduler (with Dask's default saturation, or the sessions
    submitted one call each, a worker is handed two, and at a cohort's end one worker can hold two
    sessions while the other idles)."""
    held: list = []

    def look(client) -> None:
        deadline = time.monotonic() + 30.0
        while sum(len(v) for v in client.processing().values()) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        held.append(sorted(len(v) for v in client.processing().values()))

    res = run_cohort(_cfg(tmp_path, 5), workers=2, on_started=look)
    assert held == [[1, 1]]
    assert len(res.sessions) == 5 and len({s["worker_pid"] for s in res.sessions}) == 2
