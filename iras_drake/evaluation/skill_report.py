"""The HTML report of :func:`iras_drake.evaluation.skill.evaluate_skill`, rendered from a Jinja2 template.

Files: ``index.html`` (template ``resources/templates/skill_report.html.j2``), ``evaluation.json``
(the figures) and ``scores_vs_duration.png``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from iras_drake.evaluation.metrics import METRIC_UNITS
from iras_drake.evaluation.skill import SCORES, SkillEvaluation

TEMPLATES = Path(__file__).resolve().parents[1] / "resources" / "templates"
#: Display unit and scale per SI unit (mm at the edges).
DISPLAY = {
    "m": ("mm", 1e3),
    "m/s": ("mm/s", 1e3),
    "m/s^3": ("m/s^3", 1.0),
    "s": ("s", 1.0),
    "1": ("-", 1.0),
    "count": ("count", 1.0),
}
LAYER_TEXT = {
    "subtask": "one expert model per subtask",
    "primitive": "one expert model per gesture",
    "none": "one whole-trial expert model",
}


def _bad(x) -> bool:
    return x is None or (isinstance(x, float) and not math.isfinite(x))


def _num(x, digits: int = 2, sign: bool = False) -> str:
    if _bad(x):
        return "-"
    return f"{x:+.{digits}f}" if sign else (f"{x:.3g}" if abs(x) >= 1e5 else f"{x:.{digits}f}")


def _msd(v, digits: int = 2, scale: float = 1.0) -> str:
    m, s = v[0], v[1]
    if _bad(m):
        return "-"
    return f"{_num(m * scale, digits)} \u00b1 {_num(s * scale, digits)}"


def _ci(v) -> str:
    if not v or _bad(v[0]) or _bad(v[1]):
        return "-"
    return f"[{v[0]:.2f}, {v[1]:.2f}]"


def _pval(p) -> str:
    return "-" if _bad(p) else ("< 0.001" if p < 1e-3 else f"{p:.3f}")


def environment():
    """The Jinja2 environment of the evaluation reports (autoescaped, strict undefined)."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES)),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters.update(num=_num, msd=_msd, ci=_ci, pval=_pval)
    return env


def plot_scores_vs_duration(ev: SkillEvaluation, path: Path) -> Path:
    """The composite and the eq 6.1 score against trial duration, per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in ("composite", "eq6_1") if n in ev.scores]
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4), squeeze=False)
    d = np.array([t["duration_s"] for t in ev.trials])
    g = np.array([t["group"] for t in ev.trials])
    for ax, n in zip(axes[0], names, strict=True):
        y = np.array(ev.scores[n], float)
        for i, k in enumerate(sorted(set(g.tolist()))):
            ax.scatter(d[g == k], y[g == k], s=14, marker="os^vD"[i % 5], label=k)
        ax.set_xlabel("trial duration (s)  [baseline]")
        ax.set_ylabel(f"{n} (higher = more skilled)")
        ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.13, top=0.95, wspace=0.3)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_skill_report(
    ev: SkillEvaluation,
    out_dir: str | Path,
    title: str = "IRAS skill evaluation",
    notes: list[str] | None = None,
) -> Path:
    """Write ``index.html``, ``evaluation.json`` and the plot into ``out_dir``; returns the HTML path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluation.json").write_text(json.dumps(_jsonable(ev.to_json()), indent=1))
    plot_scores_vs_duration(ev, out / "scores_vs_duration.png")
    counts: dict[str, int] = {}
    for t in ev.trials:
        counts[t["group"]] = counts.get(t["group"], 0) + 1
    contrib_groups = [g for g in ev.group_names() if g in ev.composite["mean_contribution"]]
    html = (
        environment()
        .get_template("skill_report.html.j2")
        .render(
            title=title,
            notes=list(notes or []) + ev.notes,
            ev=ev,
            layer_text=LAYER_TEXT[ev.layer],
            counts=", ".join(f"{g} {n}" for g, n in sorted(counts.items())) or "none",
            units={m: DISPLAY[u] for m, u in METRIC_UNITS.items()},
            metric_names=list(METRIC_UNITS),
            table=ev.metric_table(),
            score_names=[s for s in SCORES if s in ev.scores],
            contrib_groups=contrib_groups,
            order_sources=", ".join(sorted({t["order_source"] for t in ev.trials})) or "-",
        )
    )
    path = out / "index.html"
    path.write_text(html)
    return path


def _jsonable(x):
    """NaN/inf -> None, tuples -> lists, numpy scalars -> floats (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
