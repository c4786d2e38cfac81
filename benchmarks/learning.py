"""Benchmark of the skill-learning pipeline (thesis chapter 4) against its baselines, same run.

Prints progress on stderr and ONE JSON object on the last line of stdout:

* ``pipeline_s``: DTW + PCA + mean shift + GMM + GMR on the 22 tissue-division demos (median of 3);
* ``bandwidth_s``: the default plug-in (normal-reference) pilot bandwidth on 8,538 latent rows
  (``bandwidth_sheather_jones_s``: the Sheather-Jones plug-in on the same rows, for reference);
* ``meanshift_vs_sklearn_same_seeds``: scikit-learn's MeanShift on the same 8,538 rows, bandwidth
  the same h_o, seeded with the very cells ours starts from (our binned points), over our adaptive
  mean shift; ``meanshift_vs_sklearn_bin_seeding``: the same with sklearn's own ``bin_seeding``
  (median of 5 pairs run in turn); both single-threaded (``n_jobs=1``, one BLAS/OpenMP thread);
  ``meanshift_modes``: the modes each found and the generator's true count (an unequal number of
  modes means the two did not do the same job: read the ratio with it); ``meanshift_modes_ours_xy``
  our modes' latent coordinates;
* ``gmr_means_vs_gmr_predict``: the ``gmr`` package's vectorised ``GMM.predict`` (means only) over
  our GMR asked for means only, 10,000 time points, same GMM; ``gmr_covariances_vs_gmr_per_point``:
  the package's per-point ``condition(...).to_mvn()`` route (means and covariances; it has no
  vectorised covariance) over ours with covariances;
* ``primitives`` / ``primitives_true`` per arm, and ``rms`` per method (Table 4-1 and no-PCA), deg
  over rotational joints and mm for translation.

The old ``meanshift_speedup_vs_sklearn`` (sklearn seeded with every raw point and a flat kernel
against our binned Gaussian one) and ``gmr_speedup_vs_gmr_pkg`` (our vectorised means and
covariances against the package's per-point route) compared unlike work; they are gone.

Run: ``python benchmarks/learning.py`` (about 1-3 minutes, dominated by scikit-learn's MeanShift).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def meanshift_baselines(z: np.ndarray, h0: float, log=_log, repeats: int = 5) -> dict:
    """Our adaptive mean shift (binned cells as seeds and data, Gaussian kernel) against
    scikit-learn's MeanShift (flat kernel, raw points as data, bandwidth ``h0``) seeded with the
    same cells, and with ``bin_seeding=True``. Both single-threaded: BLAS and OpenMP pinned to one
    thread, sklearn's ``n_jobs=1`` (ours runs no pool). Ours and sklearn's ``bin_seeding`` run in
    turn ``repeats`` times and the ratio is the median of the pairs (the load is shared); the
    same-seeds run (seconds) once, against the median of ours. Times (s), ratios (sklearn / ours),
    the modes each found and ours' coordinates."""
    from sklearn.cluster import MeanShift
    from threadpoolctl import threadpool_limits

    from iras_drake.learning.meanshift import adaptive_mean_shift, bin_points

    def timed(fn):
        t0 = time.perf_counter()
        res = fn()
        return res, time.perf_counter() - t0

    cells = bin_points(z, 0.1 * h0)[0]
    ours_t, bin_t = [], []
    with threadpool_limits(1):
        for _ in range(repeats):
            ours, t = timed(lambda: adaptive_mean_shift(z, h0, adaptive=True, bin_fraction=0.1))
            ours_t.append(t)
            binned, t = timed(lambda: MeanShift(bandwidth=h0, bin_seeding=True, n_jobs=1).fit(z))
            bin_t.append(t)
        ours_s, bin_s = float(np.median(ours_t)), float(np.median(bin_t))
        log(f"our adaptive mean shift: {ours.n_clusters} modes in {ours_s:.3f} s from {len(cells)} cells of "
            f"{len(z)} rows; scikit-learn bin_seeding: {len(binned.cluster_centers_)} modes in {bin_s:.3f} s;"
            f" "
            f"scikit-learn with the same {len(cells)} seeds ...")
        same, same_s = timed(lambda: MeanShift(bandwidth=h0, seeds=cells, n_jobs=1).fit(z))
    log(f"  {len(same.cluster_centers_)} modes in {same_s:.1f} s")
    return {
        "meanshift_s": ours_s,
        "meanshift_cells": int(len(cells)),
        "sklearn_same_seeds_s": same_s,
        "sklearn_bin_seeding_s": bin_s,
        "meanshift_vs_sklearn_same_seeds": same_s / ours_s,
        "meanshift_vs_sklearn_bin_seeding": float(np.median(np.array(bin_t) / np.array(ours_t))),
        "meanshift_modes": {"ours": ours.n_clusters, "sklearn_same_seeds": int(len(same.cluster_centers_)),
                            "sklearn_bin_seeding": int(len(binned.cluster_centers_))},
        "meanshift_modes_ours_xy": np.round(ours.modes, 6).tolist(),
    }


def gmr_baselines(arm, t_q: np.ndarray, log=_log, repeats: int = 5) -> dict:
    """Our GMR against the ``gmr`` package on the same GMM (``arm``: priors, means, covariances):
    means only (ours without covariance vs the package's vectorised ``predict``) and means with
    covariances (ours vs the package's per-point ``condition().to_mvn()``). Times (s), ratios
    (package / ours), largest differences."""
    from gmr import GMM

    from iras_drake.learning.gmr import gmr

    def best(fn) -> float:
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return float(np.median(ts))

    ref = GMM(n_components=arm.n_primitives, priors=arm.priors, means=arm.means, covariances=arm.covariances)
    mean, _ = gmr(arm.priors, arm.means, arm.covariances, t_q, (0,), "total", return_covariance=False)
    ours_means_s = best(lambda: gmr(arm.priors, arm.means, arm.covariances, t_q, (0,), "total",
                                    return_covariance=False))
    pkg_mean = ref.predict(np.array([0]), t_q[:, None])
    pkg_means_s = best(lambda: ref.predict(np.array([0]), t_q[:, None]))
    mean_c, cov = gmr(arm.priors, arm.means, arm.covariances, t_q, (0,), "total")
    ours_cov_s = best(lambda: gmr(arm.priors, arm.means, arm.covariances, t_q, (0,), "total"))
    t0 = time.perf_counter()
    ref_mean = np.empty_like(mean_c)
    ref_cov = np.empty_like(cov)
    for i, ti in enumerate(t_q):
        mvn = ref.condition([0], [ti]).to_mvn()
        ref_mean[i], ref_cov[i] = mvn.mean, mvn.covariance
    pkg_cov_s = time.perf_counter() - t0
    d_means = float(np.abs(mean - pkg_mean).max())
    d_cov = float(max(np.abs(mean_c - ref_mean).max(), np.abs(cov - ref_cov).max()))
    log(f"GMR means: ours {ours_means_s * 1e3:.2f} ms, gmr predict {pkg_means_s * 1e3:.2f} ms (max diff "
        f"{d_means:.1e}); with covariances: ours {ours_cov_s * 1e3:.2f} ms, gmr per point {pkg_cov_s:.2f} s "
        f"(max diff {d_cov:.1e})")
    return {
        "gmr_means_s": ours_means_s,
        "gmr_predict_s": pkg_means_s,
        "gmr_means_vs_gmr_predict": pkg_means_s / ours_means_s,
        "gmr_covariances_s": ours_cov_s,
        "gmr_per_point_s": pkg_cov_s,
        "gmr_covariances_vs_gmr_per_point": pkg_cov_s / ours_cov_s,
        "gmr_max_abs_difference": {"means": d_means, "covariances": d_cov},
        "gmr_points": int(len(t_q)),
    }


def latent_rows(learner, n: int = 8538) -> np.ndarray:
    """The first ``n`` latent rows of the left arm's aligned demos (PCA 95 %), as mean shift sees them."""
    from iras_drake.learning.pca import fit_pca
    from iras_drake.learning.pipeline import DISPLAY

    al = learner.aligned_["left"].reshape(-1, 5)
    return fit_pca(al, 0.95, 1.0 / DISPLAY).transform(al)[:n]


def main() -> None:
    from iras_drake.data.synthetic import cohort
    from iras_drake.experiments.learning import table_4_1, table_4_2
    from iras_drake.learning.bandwidth import normal_reference_bandwidth, sheather_jones_bandwidth
    from iras_drake.learning.pipeline import LearningConfig, SkillLearner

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
    z = latent_rows(learner)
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

    # 3. mean shift: ours against scikit-learn on the same rows, same seeds / sklearn's bin seeding
    ms = meanshift_baselines(z, h0, _log)
    ms["meanshift_modes"]["true"] = int(trials[0].meta.extra["n_primitives_true"]["left"])  # rows: left arm

    # 4. GMR: 10,000 time points, same GMM
    g = gmr_baselines(model.arms["left"], np.linspace(0, model.duration_s, 10_000), _log)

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
        **ms,
        **g,
        "primitives": model.n_primitives(),
        "primitives_true": trials[0].meta.extra["n_primitives_true"],
        "rms": rms,
        "rms_units": {"rotational": "deg", "translation": "mm"},
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
