"""Benchmark of the skill-learning pipeline (thesis chapter 4) against its baselines, same run.

Prints progress on stderr and ONE JSON object on the last line of stdout:

* ``pipeline_s``: DTW + PCA + mean shift + GMM + GMR on the 22 tissue-division demos (median of 3);
* ``bandwidth_s``: the default plug-in (normal-reference) pilot bandwidth on 8,538 latent rows
  (``bandwidth_sheather_jones_s``: the Sheather-Jones plug-in on the same rows, for reference);
* ``meanshift_speedup_vs_sklearn``: scikit-learn's MeanShift with every point as a seed
  (``bin_seeding=False``, bandwidth = the same h_o) over our adaptive mean shift, same 8,538 rows;
* ``gmr_speedup_vs_gmr_pkg``: the ``gmr`` package (``condition(...).to_mvn()`` per point) over our
  vectorised GMR, 10,000 time points, means and covariances, same GMM;
* ``primitives`` / ``primitives_true`` per arm, and ``rms`` per method (Table 4-1 and no-PCA), deg
  over rotational joints and mm for translation.

Run: ``python benchmarks/learning.py`` (about 1-3 minutes, dominated by scikit-learn's MeanShift).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def main() -> None:
    from threadpoolctl import threadpool_limits

    from iras_drake.data.synthetic import cohort
    from iras_drake.experiments.learning import table_4_1, table_4_2
    from iras_drake.learning.bandwidth import normal_reference_bandwidth, sheather_jones_bandwidth
    from iras_drake.learning.gmr import gmr
    from iras_drake.learning.meanshift import adaptive_mean_shift
    from iras_drake.learning.pca import fit_pca
    from iras_drake.learning.pipeline import DISPLAY, LearningConfig, SkillLearner

    trials = cohort("tissue_division")
    n_rows = sum(t.n_frames for t in trials)
    _log(f"tissue_division: {len(trials)} demos, {n_rows} rows")

    # 1. the whole pipeline
    times = []
    learner = None
    for i in range(3):
        t0 = time.perf_counter()
        learner = SkillLearner(LearningConfig()).fit(trials)
        times.append(time.perf_counter() - t0)
        _log(f"pipeline run {i + 1}/3: {times[-1]:.3f} s")
    model = learner.model_
    stage = learner.timings_

    # 2. bandwidth on 8,538 latent rows (the left arm's aligned data, PCA 95 %)
    al = learner.aligned_["left"].reshape(-1, 5)
    pca = fit_pca(al, 0.95, 1.0 / DISPLAY)
    z = pca.transform(al)[:8538]
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        h0 = normal_reference_bandwidth(z)
    bandwidth_s = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    h_sj = sheather_jones_bandwidth(z)
    sj_s = time.perf_counter() - t0
    _log(f"bandwidth: normal reference {h0:.3f} in {bandwidth_s * 1e3:.3f} ms; "
         f"Sheather-Jones {h_sj:.3f} in {sj_s * 1e3:.1f} ms")

    # 3. mean shift: ours (adaptive, every binned point a seed) vs scikit-learn (every point a seed)
    ms_times = []
    with threadpool_limits(1):
        for _ in range(3):
            t0 = time.perf_counter()
            ours = adaptive_mean_shift(z, h0, adaptive=True)
            ms_times.append(time.perf_counter() - t0)
    ours_s = float(np.median(ms_times))
    _log(f"our adaptive mean shift: {ours.n_clusters} modes in {ours_s:.3f} s; running scikit-learn ...")
    from sklearn.cluster import MeanShift

    t0 = time.perf_counter()
    with threadpool_limits(1):
        sk = MeanShift(bandwidth=h0, bin_seeding=False, n_jobs=1).fit(z)
    sk_s = time.perf_counter() - t0
    _log(f"scikit-learn MeanShift: {len(sk.cluster_centers_)} modes in {sk_s:.1f} s")

    # 4. GMR: 10,000 time points, means and covariances
    from gmr import GMM

    arm = model.arms["left"]
    t_q = np.linspace(0, model.duration_s, 10_000)
    t0 = time.perf_counter()
    for _ in range(5):
        mean, cov = gmr(arm.priors, arm.means, arm.covariances, t_q, (0,), "total")
    ours_gmr_s = (time.perf_counter() - t0) / 5
    ref = GMM(n_components=arm.n_primitives, priors=arm.priors, means=arm.means, covariances=arm.covariances)
    t0 = time.perf_counter()
    ref_mean = np.empty_like(mean)
    ref_cov = np.empty_like(cov)
    for i, ti in enumerate(t_q):
        mvn = ref.condition([0], [ti]).to_mvn()
        ref_mean[i], ref_cov[i] = mvn.mean, mvn.covariance
    pkg_s = time.perf_counter() - t0
    gmr_err = float(max(np.abs(mean - ref_mean).max(), np.abs(cov - ref_cov).max()))
    _log(f"GMR: ours {ours_gmr_s * 1e3:.2f} ms, gmr package {pkg_s:.2f} s, max difference {gmr_err:.2e}")

    # 5. Table 4-1 and 4-2 RMS
    _log("Table 4-1 / 4-2 ...")
    t41 = table_4_1(trials)
    t42 = table_4_2(trials)
    def row(tab: dict) -> dict:
        return {a: {"rotational_deg": r["rotational_deg"], "translation_mm": r["translation_mm"],
                    "n_primitives": r["n_primitives"]} for a, r in tab.items()}

    rms = {k: row(t41[k]) for k in ("adaptive_mean_shift", "fixed_mean_shift", "kmeans")}
    rms["adaptive_without_pca"] = row(t42["without_pca"])

    out = {
        "pipeline_s": float(np.median(times)),
        "pipeline_stage_s": {k: round(v, 4) for k, v in stage.items()},
        "rows": n_rows,
        "bandwidth_s": bandwidth_s,
        "bandwidth_sheather_jones_s": sj_s,
        "bandwidth_rows": int(len(z)),
        "h0": {"normal_reference": h0, "sheather_jones": h_sj},
        "meanshift_s": ours_s,
        "sklearn_meanshift_s": sk_s,
        "meanshift_speedup_vs_sklearn": sk_s / ours_s,
        "meanshift_modes": {"ours_adaptive": ours.n_clusters, "sklearn_fixed": int(len(sk.cluster_centers_))},
        "gmr_s": ours_gmr_s,
        "gmr_pkg_s": pkg_s,
        "gmr_speedup_vs_gmr_pkg": pkg_s / ours_gmr_s,
        "gmr_max_abs_difference": gmr_err,
        "primitives": model.n_primitives(),
        "primitives_true": trials[0].meta.extra["n_primitives_true"],
        "rms": rms,
        "rms_units": {"rotational": "deg", "translation": "mm"},
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
