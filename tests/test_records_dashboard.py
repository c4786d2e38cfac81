"""The instructor dashboard (iras_drake.web.dashboard) served by uvicorn on loopback: pages,
JSON, 404s, the per-run key for erasing, plotly.js from the installed package -- and in real
headless Chromium the trainee list and a learning curve (checked on the DOM and on pixels)."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess

import httpx
import numpy as np
import pytest
from records_helpers import db_url, pg_server  # noqa: F401 - fixtures

from iras_drake.records.rules import ProficiencyRules, Reference
from iras_drake.records.store import Store
from iras_drake.web.dashboard import BAND_RGB, CURVE_RGB, DashboardServer

pytestmark = pytest.mark.timeout(300)
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
WIDTH, HEIGHT = 1000, 1500


def populate(store: Store) -> dict[str, list[float]]:
    """Three trainees (groups A, B) with improving dissection times; returns the test values."""
    store.put_references("expert", "v1", {("dissection", "task_time"): Reference(30.0, 3.0, 10)})
    tests = {}
    for k, (name, group) in enumerate((("alice", "A"), ("bob", "B"), ("carol", "A"))):
        tid = store.add_trainee(name, group=group, cohort="c1")["id"]
        sid = store.start_session(
            tid,
            "/nowhere",
            {"expert_model": "expert", "expert_model_version": "v1"},
            exercise="dissection",
            level="unguided_test",
        )
        vals = [60.0 - 4.0 * i + 2.0 * k for i in range(8)]
        for i, v in enumerate(vals):
            store.add_trial(
                sid, tid, i, "test", f"/nowhere/{i}.h5", "0" * 64, v, [("dissection", "task_time", v, "s")]
            )
        store.finish_session(sid)
        tests[name] = vals
    store.add_trainee("dave", group="B")  # no trials yet
    return tests


@pytest.fixture
def served(db_url):  # noqa: F811
    store = Store(db_url, log=lambda m: None)
    tests = populate(store)
    with DashboardServer(store, rules=ProficiencyRules(metric="task_time")) as srv:
        yield srv, store, tests
    store.close()


def test_pages_json_and_404(served):
    srv, store, tests = served
    assert srv.url.startswith("http://127.0.0.1:")
    with httpx.Client(base_url=srv.url) as c:
        r = c.get("/")
        assert r.status_code == 200
        assert re.findall(r'<tr class="trainee"><td><a href="/trainee/(\w+)">', r.text) == [
            "alice",
            "bob",
            "carol",
            "dave",
        ]
        names = re.compile(r'<tr class="trainee"><td><a href="/trainee/(\w+)">')
        assert names.findall(c.get("/", params={"per_page": 3, "page": 2}).text) == ["dave"]
        assert names.findall(c.get("/", params={"q": "B"}).text) == ["bob", "dave"]  # group B
        assert c.get("/", params={"per_page": 3, "page": 3}).status_code == 404
        assert c.get("/", params={"page": "x"}).status_code == 404
        r = c.get("/trainee/alice")
        assert r.status_code == 200 and 'id="curve-dissection"' in r.text and "plotly.min.js" in r.text
        j = c.get("/api/trainee/alice/curves").json()
        assert [t["values"]["dissection"] for t in j["trials"]] == tests["alice"]
        assert j["expert"]["dissection"] == {"mean": 30.0, "sd": 3.0, "n": 10}
        assert [t["pseudonym"] for t in c.get("/api/trainees").json()] == ["alice", "bob", "carol", "dave"]
        r = c.get("/cohort", params={"exercise": "dissection"})
        assert r.status_code == 200 and "group A" in r.text and "group B" in r.text
        assert "Welch" not in r.text  # group B has one trainee with tests: no t-test
        js = c.get("/static/plotly.min.js")
        assert js.status_code == 200 and len(js.content) > 1_000_000 and b"plotly" in js.content[:2000]
        for path in (
            "/trainee/nobody",
            "/api/trainee/nobody/curves",
            "/session/999/files/report/index.html",
            "/session/1/files/../../../etc/passwd",
            "/session/abc/files/x",
            "/no/such/page",
            "/cohort?exercise=nosuch",
        ):
            r = c.get(path)
            assert r.status_code == 404, path
            assert "404" in r.text and "Traceback" not in r.text, path
        assert "nobody" in c.get("/trainee/nobody").text


def test_erasing_needs_the_run_key_and_the_origin(served):
    srv, store, _ = served
    form = {"confirm": "bob"}
    with httpx.Client(base_url=srv.url, follow_redirects=False) as c:
        assert c.post("/trainee/bob/erase", data=form, headers={"Origin": srv.url}).status_code == 403
        assert (
            c.post(
                "/trainee/bob/erase", data=dict(form, key="wrong"), headers={"Origin": srv.url}
            ).status_code
            == 403
        )
        # the right key from another origin (a page elsewhere in the browser) is refused too
        assert (
            c.post(
                "/trainee/bob/erase",
                data=dict(form, key=srv.secret.token),
                headers={"Origin": "http://evil.example"},
            ).status_code
            == 403
        )
        assert store.find_trainee("bob") is not None
        # the URL printed in the terminal sets the key cookie; then the page's own form works
        assert c.get("/", params={"key": srv.secret.token}).status_code == 200
        assert "erase" in c.get("/trainee/bob").text
        assert (
            c.post("/trainee/bob/erase", data={"confirm": "bo"}, headers={"Origin": srv.url}).status_code
            == 400
        )
        r = c.post("/trainee/bob/erase", data=form, headers={"Origin": srv.url})
        assert r.status_code == 303 and store.find_trainee("bob") is None
        assert c.get("/trainee/bob").status_code == 404


def _chromium(args: list[str], out_dir, timeout: int = 120) -> str:
    assert CHROMIUM is not None, "no chromium on PATH: install Debian's chromium (README test command)"
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={out_dir / 'profile'}",
        f"--window-size={WIDTH},{HEIGHT}",
        "--virtual-time-budget=6000",
        *args,
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    return out


def _near(img: np.ndarray, rgb, tol: float = 40.0) -> np.ndarray:
    return np.abs(img * 255.0 - np.asarray(rgb, float)).max(axis=-1) <= tol


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_dashboard_in_headless_chromium_shows_the_list_and_a_learning_curve(served, tmp_path):
    import matplotlib.image as mpimg

    srv, _, tests = served
    dom = _chromium(["--dump-dom", srv.url + "/"], tmp_path)
    assert re.findall(r'<tr class="trainee"><td><a href="/trainee/(\w+)">', dom) == [
        "alice",
        "bob",
        "carol",
        "dave",
    ]
    dom = _chromium(["--dump-dom", srv.url + "/trainee/alice"], tmp_path)
    # plotly drew the figure: an SVG with the trainee's trace, one marker per test
    assert 'class="main-svg"' in dom and 'class="scatterlayer' in dom
    assert dom.count('class="point"') >= len(tests["alice"])
    assert "expert mean ± 1 sd" in dom and 'class="js-fill"' in dom
    shots = {}
    for name in ("alice", "dave"):
        png = tmp_path / f"{name}.png"
        _chromium([f"--screenshot={png}", srv.url + f"/trainee/{name}"], tmp_path)
        assert png.is_file(), f"no screenshot of {name}'s page"
        shots[name] = mpimg.imread(str(png))[..., :3].astype(float)
    band_rgb = 255 * 0.65 + 0.35 * np.asarray(BAND_RGB, float)  # the band's fill over white
    curve, band = _near(shots["alice"], CURVE_RGB), _near(shots["alice"], band_rgb, 12)
    assert curve.sum() > 300 and band.sum() > 2000, (curve.sum(), band.sum())
    # the curve falls (the times improve): its pixels sit lower on the right than on the left
    rows, cols = np.nonzero(curve)
    left, right = rows[cols < np.percentile(cols, 25)], rows[cols > np.percentile(cols, 75)]
    assert right.mean() > left.mean() + 20
    # and the band lies below the curve's start (the expert is faster than the early trials)
    assert np.nonzero(band)[0].mean() > left.mean()
    # the control: a trainee without trials has no curve on the page
    assert _near(shots["dave"], CURVE_RGB).sum() == 0 and _near(shots["dave"], band_rgb, 12).sum() == 0


def test_cohort_comparison_per_test_and_welch_on_the_last_tests():
    from scipy import stats

    from iras_drake.web.dashboard import cohort_figure

    rows = []
    last = {"A": [], "B": []}
    for k, (name, grp) in enumerate((("a1", "A"), ("a2", "A"), ("a3", "A"), ("b1", "B"), ("b2", "B"))):
        for i in range(3):
            v = 50.0 - 5 * i + k + (10 if grp == "B" else 0)
            rows.append((name, grp, "c", 1, i, "dissection", v))
            rows.append((name, grp, "c", 1, i, "clipping", -v))  # another exercise: not shown
        last[grp].append(v)
    fig, table = cohort_figure(rows, "task_time", "dissection", None)
    assert [d["name"] for d in fig["data"]] == ["group A", "group B"]
    assert fig["data"][0]["y"] == pytest.approx([51.0, 46.0, 41.0])  # mean over a1..a3 per test
    assert table[0]["welch_p"] == pytest.approx(stats.ttest_ind(last["A"], last["B"], equal_var=False).pvalue)
    assert cohort_figure(rows, "task_time", "dissection", "other")[1] == []  # another cohort: nobody
