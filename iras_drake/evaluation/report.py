"""The HTML report of an evaluation: tables and PNG plots (matplotlib, Agg) in one folder.

Files: ``index.html``, ``evaluation.json`` (the figures), ``fig_6_4_session_loglik.png`` (mean
log-likelihood per test session with sd bars, as Fig 6-4), ``metrics_by_group.png`` (metric
distributions per group), ``score_vs_duration.png`` (the skill score beside the duration baseline)
and ``card_<subject>.png`` (per-trainee score cards).
"""

from __future__ import annotations

import html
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


def _table(head: list[str], rows: list[list[str]], cls: str = "") -> str:
    h = "".join(f"<th>{c}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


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


_CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:0.6em 0 1.4em}
td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}
th{background:#eee}.note{background:#fff4d6;border:1px solid #e0b84a;padding:0.6em 1em}
.card{display:inline-block;border:1px solid #ccc;margin:6px;padding:6px;vertical-align:top}
img{max-width:100%}"""


def write_report(
    ev: Evaluation, out_dir: str | Path, title: str = "IRAS skill evaluation", notes: list[str] | None = None
) -> Path:
    """Write ``index.html``, ``evaluation.json`` and the PNGs into ``out_dir``; returns the HTML path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = ev.to_json()
    (out / "evaluation.json").write_text(json.dumps(summary, indent=1, default=float))
    plot_session_curves(
        ev, out / "fig_6_4_session_loglik.png", FULL if FULL in ev.scores else next(iter(ev.scores))
    )
    if NO_IDENTITY in ev.scores and FULL in ev.scores:
        plot_session_curves(ev, out / "fig_6_4_session_loglik_no_identity.png", NO_IDENTITY)
    plot_metric_distributions(ev, out / "metrics_by_group.png")
    plot_score_vs_duration(ev, out / "score_vs_duration.png")
    parts = [f"<h1>{html.escape(title)}</h1>"]
    for n in notes or []:
        parts.append(f'<p class="note">{html.escape(n)}</p>')
    parts.append(
        f"<p>Expert model: subject <b>{html.escape(ev.expert_subject)}</b>, one Gaussian HMM per subtask "
        "(full transition, full covariance, K-means initialisation, EM); the expert's subject is not "
        f"among the scored trials. {len(ev.trainee_trials)} trainee trials in groups {', '.join(ev.groups)}. "
        "Log-likelihoods are in nats of the standardised features of eq 6.1; Megali's S<sub>m</sub> "
        "(eq 2.26) is lower when closer to the expert.</p>"
    )
    # states and CV
    rows = []
    for fs, d in ev.n_states.items():
        for st, k in d.items():
            cvt = ev.cv_tables[fs].get(st, {})
            rows.append(
                [
                    _SET_LABEL.get(fs, fs),
                    st,
                    str(k),
                    ", ".join(f"{kk}: {v:.2f}" for kk, v in sorted(cvt.items())) or "fixed",
                ]
            )
    parts.append(
        "<h2>Expert HMMs</h2>"
        + _table(["features", "subtask", "states", "cross-validation (held-out nats/frame by states)"], rows)
    )
    # Table 6-1, and the same ranking by duration alone (the baseline)
    for fs in list(ev.scores) + ["duration"]:
        tn = ev.top_n_duration() if fs == "duration" else ev.top_n(fs)
        ns = list(next(iter(tn.values())))
        rows = [[st] + [f"{100 * v[n]:.1f}%" for n in ns] for st, v in tn.items()]
        parts.append(
            f"<h2>Table 6-1: share of group {ev.groups[0]} in the top N ({_SET_LABEL.get(fs, fs)})</h2>"
            + _table(["subtask"] + [f"top {n}" for n in ns], rows)
        )
    # scores with the duration baseline
    st_ = ev.score_table()
    rows = []
    for k, row in st_.items():
        t = row.get("test")
        rows.append(
            [k]
            + [_fmt(*row[g], digits=3 if "megali" not in k else 2) for g in ev.groups]
            + ([f"{t['t']:.2f}", _p(t["p"])] if t else ["-", "-"])
            + [_p(row["test_subject_means"]["p"]) if "test_subject_means" in row else "-"]
        )
    parts.append(
        "<h2>Skill scores beside the duration baseline</h2><p>Trial duration alone is reported as a "
        "baseline score beside every skill score (DESIGN.md); a skill score that does not beat it adds "
        "little.</p>"
        + _table(
            ["score"] + [f"group {g}" for g in ev.groups] + ["Welch t", "p (trials)", "p (subject means)"],
            rows,
        )
    )
    sv = ev.skill_validity()
    if sv:
        rows = [[k, f"{v['spearman']:.3f}", f"{v['auc_top_vs_bottom_third']:.3f}"] for k, v in sv.items()]
        parts.append(
            "<h3>Validity against the true (simulated) skill</h3>"
            + _table(["score (higher = more skilled)", "Spearman rho", "AUC top vs bottom third"], rows)
        )
    parts.append('<img src="score_vs_duration.png" alt="score vs duration">')
    # Fig 6-4
    parts.append(
        '<h2>Fig 6-4: mean log-likelihood per test session</h2><img src="fig_6_4_session_loglik.png">'
    )
    if (out / "fig_6_4_session_loglik_no_identity.png").exists():
        parts.append('<img src="fig_6_4_session_loglik_no_identity.png">')
    # Tables 6-2 / 6-3
    mt = ev.metric_table()
    rows = []
    for m, row in mt.items():
        unit, scale = _DISPLAY[METRIC_UNITS[m]]
        dig = 3 if unit in ("-",) or m.startswith("rms") else 1
        cells = [_fmt(row[g][0] * scale, row[g][1] * scale, dig) for g in ev.groups]
        cells.append(_fmt(row["expert"][0] * scale, row["expert"][1] * scale, dig))
        t = row.get("test")
        cells += [_p(t["p"]) if t else "-"]
        cells += [_p(row["test_subject_means"]["p"]) if "test_subject_means" in row else "-"]
        rows.append([f"{m} ({unit})"] + cells)
    parts.append(
        "<h2>Tables 6-2 / 6-3: motion metrics (test sessions, mean &plusmn; sd)</h2><p>p-values: Welch's "
        "t-test over all test trials (as the thesis) and over the per-subject means (the trials of one "
        "subject are not independent; this one is the cautious figure).</p>"
        + _table(
            ["metric"]
            + [f"group {g}" for g in ev.groups]
            + ["expert", "Welch p (trials)", "p (subject means)"],
            rows,
        )
    )
    parts.append('<img src="metrics_by_group.png" alt="metric distributions">')
    # per subtask metrics (compact: time and path lengths)
    rows = []
    g = np.array(ev.group_of_trials())
    for st, ms in ev.subtask_metrics.items():
        for m in ("task_time", "path_length_left", "path_length_right"):
            unit, scale = _DISPLAY[METRIC_UNITS[m]]
            cells = []
            for k in ev.groups:
                v = np.array([r[m] for r, gg in zip(ms, g, strict=True) if gg == k]) * scale
                cells.append(_fmt(float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0))
            rows.append([st, f"{m} ({unit})"] + cells)
    parts.append(
        "<h3>Per subtask</h3>" + _table(["subtask", "metric"] + [f"group {k}" for k in ev.groups], rows)
    )
    # score cards
    parts.append("<h2>Per-trainee score cards</h2>")
    subjects = sorted({t["subject"] for t in ev.trainee_trials})
    fs0 = NO_IDENTITY if NO_IDENTITY in ev.scores else next(iter(ev.scores))
    mean_score = {
        s: np.mean(
            [ev.scores[fs0][i].loglik_per_frame for i, t in enumerate(ev.trainee_trials) if t["subject"] == s]
        )
        for s in subjects
    }
    rank = {s: r + 1 for r, s in enumerate(sorted(subjects, key=lambda s: -mean_score[s]))}
    for s in subjects:
        idx = [i for i, t in enumerate(ev.trainee_trials) if t["subject"] == s]
        png = plot_card(ev, s, out / f"card_{s}.png")
        grp = ev.trainee_trials[idx[0]]["group"]
        lines = [
            f"<b>{html.escape(s)}</b> (group {html.escape(grp)}), rank {rank[s]} of {len(subjects)} "
            f"by mean score ({fs0})"
        ]
        for fs in ev.scores:
            v = [ev.scores[fs][i].loglik_per_frame for i in idx]
            mg = [ev.scores[fs][i].megali for i in idx]
            sm = f", S<sub>m</sub> {np.mean(mg):.2f}" if np.all(np.isfinite(mg)) else ""
            lines.append(f"{fs}: {np.mean(v):.3f} nats/frame{sm}")
        d = [ev.trainee_trials[i]["duration_s"] for i in idx]
        pl = [ev.metrics[i]["path_length_left"] * 1e3 for i in idx]
        pr = [ev.metrics[i]["path_length_right"] * 1e3 for i in idx]
        lines.append(
            f"task time {np.mean(d):.1f} s; path left {np.mean(pl):.0f} mm, right {np.mean(pr):.0f} mm"
        )
        sk = ev.trainee_trials[idx[0]]["skill"]
        if np.isfinite(sk):
            lines.append(
                f"simulated skill (truth) {np.mean([ev.trainee_trials[i]['skill'] for i in idx]):.2f}"
            )
        parts.append(f'<div class="card">{"<br>".join(lines)}<br><img src="{png.name}"></div>')
    doc = (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_CSS}</style></head><body>{''.join(parts)}</body></html>"
    )
    path = out / "index.html"
    path.write_text(doc)
    return path
