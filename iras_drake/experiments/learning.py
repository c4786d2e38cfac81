"""The experiments of thesis chapter 4 on the synthetic demonstrations (Tables 4-1, 4-2, Figs 4-3, 4-5, 4-6).

Each function takes the demonstrations (default: the built-in cohort), runs the pipeline, and
returns plain data (tables) or writes a PNG (figures, matplotlib Agg). Units in the tables: RMS
of eq 4.14 in deg over the rotational joints and mm for translation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from iras_drake.conventions import ARMS, JOINTS, arm_slice, joint_display_unit
from iras_drake.learning.pipeline import DISPLAY, LearningConfig, SkillLearner


def _demos(trials: Sequence | None, cohort_name: str = "tissue_division", subject: str | None = None):
    if trials is None:
        from iras_drake.data.synthetic import cohort

        trials = cohort(cohort_name)
    if subject is not None:
        trials = [t for t in trials if t.meta.subject == subject]
    return list(trials)


def _rms_row(model) -> dict:
    return {a: {"n_primitives": m.n_primitives, "rotational_deg": m.info["rms_deg"],
                "translation_mm": m.info["rms_mm"]} for a, m in model.arms.items()}


def table_4_1(trials: Sequence | None = None, config: LearningConfig | None = None,
              progress: Callable[[str, float], None] | None = None) -> dict:
    """Table 4-1: RMS (eq 4.14) of adaptive mean shift, fixed-bandwidth mean shift (same ``h_o``)
    and K-means (the adaptive method's count per arm)."""
    trials = _demos(trials)
    cfg = config or LearningConfig()
    out: dict = {}
    ad = SkillLearner(replace(cfg, clustering="adaptive")).fit(trials).model_
    out["adaptive_mean_shift"] = _rms_row(ad)
    if progress:
        progress("fixed", 1 / 3)
    fx = SkillLearner(replace(cfg, clustering="fixed")).fit(trials).model_
    out["fixed_mean_shift"] = _rms_row(fx)
    if progress:
        progress("kmeans", 2 / 3)
    km = {}
    for a in cfg.arms:
        k = ad.arms[a].n_primitives
        m = SkillLearner(replace(cfg, clustering="kmeans", n_clusters=k, arms=(a,))).fit(trials).model_
        km.update(_rms_row(m))
    out["kmeans"] = km
    if progress:
        progress("done", 1.0)
    out["primitives_true"] = trials[0].meta.extra.get("n_primitives_true")
    out["units"] = {"rotational": "deg", "translation": "mm"}
    return out


def table_4_2(trials: Sequence | None = None, config: LearningConfig | None = None) -> dict:
    """Table 4-2: RMS (eq 4.14) with and without PCA before the adaptive mean shift."""
    trials = _demos(trials)
    cfg = config or LearningConfig()
    with_pca = SkillLearner(replace(cfg, use_pca=True)).fit(trials).model_
    without = SkillLearner(replace(cfg, use_pca=False)).fit(trials).model_
    return {"with_pca": _rms_row(with_pca), "without_pca": _rms_row(without),
            "n_latent": {a: m.info["n_latent"] for a, m in with_pca.arms.items()},
            "units": {"rotational": "deg", "translation": "mm"}}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_4_3(out: str | Path, trials: Sequence | None = None, config: LearningConfig | None = None) -> Path:
    """Fig 4-3: raw vs DTW-aligned demonstrations, per arm and axis (deg / mm against s)."""
    trials = _demos(trials)
    learner = SkillLearner(config or LearningConfig()).fit(trials)
    plt = _plt()
    fig, axes = plt.subplots(5, 4, figsize=(16, 13), sharex="col")
    for c, arm in enumerate(ARMS):
        for j in range(5):
            ax_raw, ax_al = axes[j, 2 * c], axes[j, 2 * c + 1]
            for t in trials:
                ax_raw.plot(t.time - t.time[0], t.measured_js[:, arm_slice(arm)][:, j] * DISPLAY[j], lw=0.6)
            for a in learner.aligned_[arm]:
                ax_al.plot(learner.time_, a[:, j] * DISPLAY[j], lw=0.6)
            unit = joint_display_unit(j)
            ax_raw.set_ylabel(f"{arm} {JOINTS[j]} ({unit})")
            if j == 0:
                ax_raw.set_title(f"{arm}: raw")
                ax_al.set_title(f"{arm}: after DTW")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"Fig 4-3: {len(trials)} demonstrations of {trials[0].meta.task}, raw and aligned")
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.05, top=0.93, wspace=0.3, hspace=0.15)
    out = Path(out)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def figure_4_5(out: str | Path, trials: Sequence | None = None, config: LearningConfig | None = None) -> Path:
    """Fig 4-5: GMM encoding (component means +- 1 sd per axis) and the GMR mean with its
    +- 1 sd band, per arm and axis, over the aligned demonstrations (deg / mm against s)."""
    trials = _demos(trials)
    learner = SkillLearner(config or LearningConfig()).fit(trials)
    model = learner.model_
    plt = _plt()
    fig, axes = plt.subplots(5, 4, figsize=(16, 13), sharex=True)
    t = np.linspace(0, model.duration_s, 600)
    for c, arm in enumerate(ARMS):
        m = model.arms[arm]
        mean, cov = m.predict(t, model.mixture_covariance)
        for j in range(5):
            s = DISPLAY[j]
            ax_g, ax_r = axes[j, 2 * c], axes[j, 2 * c + 1]
            for a in learner.aligned_[arm]:
                ax_g.plot(learner.time_, a[:, j] * s, color="0.8", lw=0.4)
                ax_r.plot(learner.time_, a[:, j] * s, color="0.85", lw=0.4)
            for k in range(m.n_primitives):
                mu = m.means[k]
                sd = np.sqrt(np.clip(np.diag(m.covariances[k]), 0, None))
                ax_g.errorbar(mu[0], mu[1 + j] * s, xerr=sd[0], yerr=sd[1 + j] * s, fmt="o", ms=4, capsize=2)
            sd = np.sqrt(np.clip(cov[:, j, j], 0, None))
            ax_r.fill_between(t, (mean[:, j] - sd) * s, (mean[:, j] + sd) * s, alpha=0.3, color="C0")
            ax_r.plot(t, mean[:, j] * s, color="C0", lw=1.5)
            ax_g.set_ylabel(f"{arm} {JOINTS[j]} ({joint_display_unit(j)})")
            if j == 0:
                ax_g.set_title(f"{arm}: GMM, {m.n_primitives} components")
                ax_r.set_title(f"{arm}: GMR mean +- 1 sd ({model.mixture_covariance})")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"Fig 4-5: GMM encoding and GMR of {model.task}")
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.05, top=0.93, wspace=0.3, hspace=0.15)
    out = Path(out)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def figure_4_6(out: str | Path, trials: Sequence | None = None, config: LearningConfig | None = None) -> Path:
    """Fig 4-6: 3D tool-tip paths (world, mm) of the demonstrations and of the reconstruction."""
    from iras_drake.trainer.kinematics import tip_position_world

    trials = _demos(trials)
    model = SkillLearner(config or LearningConfig()).fit(trials).model_
    plt = _plt()
    fig = plt.figure(figsize=(13, 6))
    ax1 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    colours = {"left": "tab:red", "right": "tab:blue"}
    for t in trials:
        p = tip_position_world(t.measured_js) * 1e3
        for i, arm in enumerate(ARMS):
            ax1.plot(*p[:, i].T, color=colours[arm], lw=0.4, alpha=0.6)
    q = model.predict_joints(np.linspace(0, model.duration_s, 800))
    p = tip_position_world(q) * 1e3
    for i, arm in enumerate(ARMS):
        ax2.plot(*p[:, i].T, color=colours[arm], lw=2, label=arm)
        ax2.scatter(*p[0, i], color=colours[arm], marker="o")
        ax2.scatter(*p[-1, i], color=colours[arm], marker="x")
    titles = (f"(a) {len(trials)} demonstrations", "(b) GMR reconstruction (o start, x end)")
    for ax, title in zip((ax1, ax2), titles, strict=True):
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.set_title(title)
    ax2.legend()
    fig.suptitle(f"Fig 4-6: tool-tip paths of {model.task} (left red, right blue)")
    out = Path(out)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
