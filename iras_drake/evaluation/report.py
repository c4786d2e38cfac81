"""The HTML report of the thesis' evaluation (6.1): Jinja2 template ``thesis_report.html.j2`` and PNG plots.

Files: ``index.html``, ``evaluation.json`` (the figures), ``fig_6_4_session_loglik.png`` (mean
log-likelihood per test session with sd bars, as Fig 6-4), ``metrics_by_group.png`` (metric
distributions per group), ``score_vs_duration.png`` (the skill score beside the duration baseline)
and ``card_<subject>.png`` (per-trainee score cards).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from iras_drake.evaluation.metrics import METRIC_UNITS
from iras_drake.evaluation.pipeline import FULL, NO_IDENTITY, Evaluation
from iras_drake.evaluation.skill_report import DISPLAY as _DISPLAY

_SET_LABEL = {FULL: "all features of eq 6.1", NO_IDENTITY: "identity-bearing features removed",
              "duration": "baseline: ranked by subtask duration alone, shortest first"}


def _plt():
    """pyplot on the Agg backend. Figures use fixed margins, not tight_layout (which draws twice)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fmt(m: float, s: float, digits: int = 1) -> str:
    if m is None or (isinstance(m, float) and math.isnan(m)):
        return "-"
    if abs(m) >= 1e5:  # e.g. dimensionless jerk
        return f"{m:.3g} &plusmn; {s:.2g}"
    return f"{m:.{digits}f} &plusmn; {s:.{digits}f}"


def _p(p: float) -> str:
    return "&lt; 0.001" if p < 1e-3 else f"{p:.3f}"


def relative_src(path: str | Path, page_dir: str | Path) -> str:
    """``path`` relative to the folder of a page (URL form, ``/`` separators), for ``src``."""
    import os
    from urllib.parse import quote

    rel = os.path.relpath(Path(path).resolve(), Path(page_dir).resolve())
    return quote(Path(rel).as_posix())


def plot_session_curves(ev: Evaluation, path: Path, feature_set: str = FULL) -> Path:
    """Fig 6-4: mean raw log-likelihood per test session and group with sd bars, one panel per subtask."""
    plt = _plt()
    from matplotlib.ticker import MaxNLocator

    curves = ev.session_curves(feature_set)
    n = len(curves)
    cols = 2 if n > 1 else 1
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.5 * cols, 3.4 * rows), squeeze=False)
    styles = ["-", "--", ":", "-."]
    for ax, (name, by_group) in zip(axes.ravel(), curves.items(), strict=False):
        for i, (g, pts) in enumerate(by_group.items()):
            k, m, s = (np.array(v) for v in zip(*pts, strict=True)) if pts else ([], [], [])
            ax.errorbar(
                np.asarray(k) + 0.08 * i,
                m,
                yerr=s,
                ls=styles[i % 4],
                color="k" if i == 0 else "0.45",
                capsize=3,
                marker="o",
                ms=3,
                label=f"group {g}",
            )
        ax.set_title(f"subtask {name}")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("test session")
        ax.set_ylabel("log-likelihood (nats)")
        ax.legend(fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.suptitle(f"Mean log-likelihood per test session ({_SET_LABEL.get(feature_set, feature_set)})")
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.09, top=0.9, wspace=0.3, hspace=0.45)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


_BOX_METRICS = (
    "task_time",
    "path_length_left",
    "path_length_right",
    "mean_speed_right",
    "idle_time",
    "rms_jerk_right",
)


def plot_metric_distributions(ev: Evaluation, path: Path) -> Path:
    """Box plots of the main metrics per group, with the expert beside."""
    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    g = np.array(ev.group_of_trials())
    for ax, m in zip(axes.ravel(), _BOX_METRICS, strict=True):
        unit, scale = _DISPLAY[METRIC_UNITS[m]]
        data = [
            np.array([r[m] for r, gg in zip(ev.metrics, g, strict=True) if gg == k]) * scale
            for k in ev.groups
        ]
        data.append(np.array([r[m] for r in ev.expert_metrics]) * scale)
        ax.boxplot(data, tick_labels=[f"group {k}" for k in ev.groups] + ["expert"])
        ax.set_title(m.replace("_", " "))
        ax.set_ylabel(unit)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.07, top=0.94, wspace=0.3, hspace=0.35)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_score_vs_duration(ev: Evaluation, path: Path) -> Path:
    """The HMM score (per frame) against the duration baseline, per group."""
    plt = _plt()
    sets = list(ev.scores)
    fig, axes = plt.subplots(1, len(sets), figsize=(5.5 * len(sets), 4), squeeze=False)
    d = np.array([t["duration_s"] for t in ev.trainee_trials])
    g = np.array(ev.group_of_trials())
    for ax, fs in zip(axes[0], sets, strict=True):
        y = np.array([s.loglik_per_frame for s in ev.scores[fs]])
        for i, k in enumerate(ev.groups):
            ax.scatter(d[g == k], y[g == k], s=12, marker="os^v"[i % 4], label=f"group {k}")
        ax.set_xlabel("trial duration (s)  [baseline score]")
        ax.set_ylabel("log-likelihood per frame (nats/frame)")
        ax.set_title(_SET_LABEL.get(fs, fs))
        ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.13, top=0.9, wspace=0.3)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_card(ev: Evaluation, subject: str, path: Path) -> Path:
    """A trainee's score card: per-frame log-likelihood per test (both feature sets) and duration."""
    plt = _plt()
    idx = [i for i, t in enumerate(ev.trainee_trials) if t["subject"] == subject]
    sess = [ev.trainee_trials[i]["session"] for i in idx]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 2.6))
    for fs in ev.scores:
        a1.plot(sess, [ev.scores[fs][i].loglik_per_frame for i in idx], marker="o", ms=3, label=fs)
    a1.set_xlabel("test session")
    a1.set_ylabel("nats/frame")
    a1.legend(fontsize=7)
    a2.plot(sess, [ev.trainee_trials[i]["duration_s"] for i in idx], marker="s", ms=3, color="k")
    a2.axhline(
        np.mean([r["task_time"] for r in ev.expert_metrics]), ls="--", color="0.5", label="expert mean"
    )
    a2.set_xlabel("test session")
    a2.set_ylabel("task time (s)")
    a2.legend(fontsize=7)
    fig.suptitle(f"{subject}")
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.2, top=0.85, wspace=0.35)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def write_report(
    ev: Evaluation, out_dir: str | Path, title: str = "IRAS skill evaluation", notes: list[str] | None = None,
    videos: list[tuple[str, str | Path]] | None = None,
) -> Path:
    """Write ``index.html`` (template ``thesis_report.html.j2``), ``evaluation.json`` and the PNGs.

    ``videos``: (label, file) of each trial's laparoscope video, embedded in the page as HTML5
    ``<video>`` elements with paths relative to ``out_dir`` (the files stay beside their trials)."""
    from markupsafe import Markup

    from iras_drake.evaluation.skill_report import environment

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = ev.to_json()
    (out / "evaluation.json").write_text(json.dumps(summary, indent=1, default=float))
    plot_session_curves(
        ev, out / "fig_6_4_session_loglik.png", FULL if FULL in ev.scores else next(iter(ev.scores))
    )
    figs_6_4 = ["fig_6_4_session_loglik.png"]
    if NO_IDENTITY in ev.scores and FULL in ev.scores:
        plot_session_curves(ev, out / "fig_6_4_session_loglik_no_identity.png", NO_IDENTITY)
        figs_6_4.append("fig_6_4_session_loglik_no_identity.png")
    plot_metric_distributions(ev, out / "metrics_by_group.png")
    plot_score_vs_duration(ev, out / "score_vs_duration.png")

    def fmt(*a, **k):
        return Markup(_fmt(*a, **k))  # numbers and the &plusmn; entity only

    def p(x):
        return Markup(_p(x))

    states = []
    for fs, d in ev.n_states.items():
        for st, k in d.items():
            cvt = ev.cv_tables[fs].get(st, {})
            states.append([_SET_LABEL.get(fs, fs), st, str(k),
                           ", ".join(f"{kk}: {v:.2f}" for kk, v in sorted(cvt.items())) or "fixed"])
    top_tables = []
    for fs in list(ev.scores) + ["duration"]:
        tn = ev.top_n_duration() if fs == "duration" else ev.top_n(fs)
        ns = list(next(iter(tn.values())))
        top_tables.append({"label": _SET_LABEL.get(fs, fs), "ns": ns,
                           "rows": [[st] + [f"{100 * v[n]:.1f}%" for n in ns] for st, v in tn.items()]})
    score_rows = []
    for k, row in ev.score_table().items():
        t = row.get("test")
        score_rows.append(
            [k] + [fmt(*row[g], digits=3 if "megali" not in k else 2) for g in ev.groups]
            + ([f"{t['t']:.2f}", p(t["p"])] if t else ["-", "-"])
            + [p(row["test_subject_means"]["p"]) if "test_subject_means" in row else "-"])
    validity = [[k, f"{v['spearman']:.3f}", f"{v['auc_top_vs_bottom_third']:.3f}"]
                for k, v in ev.skill_validity().items()]
    metric_rows = []
    for m, row in ev.metric_table().items():
        unit, scale = _DISPLAY[METRIC_UNITS[m]]
        dig = 3 if unit in ("-",) or m.startswith("rms") else 1
        cells = [fmt(row[g][0] * scale, row[g][1] * scale, dig) for g in ev.groups]
        cells.append(fmt(row["expert"][0] * scale, row["expert"][1] * scale, dig))
        t = row.get("test")
        cells += [p(t["p"]) if t else "-"]
        cells += [p(row["test_subject_means"]["p"]) if "test_subject_means" in row else "-"]
        metric_rows.append([f"{m} ({unit})"] + cells)
    sub_rows = []
    g = np.array(ev.group_of_trials())
    for st, ms in ev.subtask_metrics.items():
        for m in ("task_time", "path_length_left", "path_length_right"):
            unit, scale = _DISPLAY[METRIC_UNITS[m]]
            cells = []
            for k in ev.groups:
                v = np.array([r[m] for r, gg in zip(ms, g, strict=True) if gg == k]) * scale
                cells.append(fmt(float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0))
            sub_rows.append([st, f"{m} ({unit})"] + cells)
    subjects = sorted({t["subject"] for t in ev.trainee_trials})
    fs0 = NO_IDENTITY if NO_IDENTITY in ev.scores else next(iter(ev.scores))
    mean_score = {
        s: np.mean([ev.scores[fs0][i].loglik_per_frame for i, t in enumerate(ev.trainee_trials)
                    if t["subject"] == s])
        for s in subjects
    }
    rank = {s: r + 1 for r, s in enumerate(sorted(subjects, key=lambda s: -mean_score[s]))}
    cards = []
    for s in subjects:
        idx = [i for i, t in enumerate(ev.trainee_trials) if t["subject"] == s]
        png = plot_card(ev, s, out / f"card_{s}.png")
        lines = []
        for fs in ev.scores:
            v = [ev.scores[fs][i].loglik_per_frame for i in idx]
            mg = [ev.scores[fs][i].megali for i in idx]
            lines.append({"set": fs, "loglik": f"{np.mean(v):.3f}",
                          "megali": f"{np.mean(mg):.2f}" if np.all(np.isfinite(mg)) else None})
        sk = [ev.trainee_trials[i]["skill"] for i in idx]
        cards.append({
            "subject": s, "group": ev.trainee_trials[idx[0]]["group"], "rank": rank[s], "lines": lines,
            "time": f"{np.mean([ev.trainee_trials[i]['duration_s'] for i in idx]):.1f}",
            "left": f"{np.mean([ev.metrics[i]['path_length_left'] * 1e3 for i in idx]):.0f}",
            "right": f"{np.mean([ev.metrics[i]['path_length_right'] * 1e3 for i in idx]):.0f}",
            "skill": f"{np.mean(sk):.2f}" if np.all(np.isfinite(sk)) else None, "png": png.name})
    html = environment().get_template("thesis_report.html.j2").render(
        title=title, notes=notes or [], ev=ev, n_subjects=len(subjects), fs0=fs0, states=states,
        top_tables=top_tables, first_group=ev.groups[0], score_rows=score_rows, validity=validity,
        figs_6_4=figs_6_4, metric_rows=metric_rows, sub_rows=sub_rows, cards=cards,
        videos=[{"label": label, "src": relative_src(path, out)} for label, path in videos or []])
    path = out / "index.html"
    path.write_text(html)
    return path
