"""Plot helpers shared by commands (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

from pathlib import Path


def pyplot():
    """matplotlib.pyplot with the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: str | Path) -> Path:
    """Save and close a figure; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    pyplot().close(fig)
    return path


def guidance_figure(runs: dict, path: str | Path) -> Path:
    """Fig 3-9 kind of plot: reference (red) vs executed (black) tip paths, and tip error vs time."""
    import numpy as np

    from iras_drake.trainer.kinematics import tip_position_world

    plt = pyplot()
    fig = plt.figure(figsize=(13, 8))
    run = runs.get("with_user") or next(iter(runs.values()))
    p, pr = tip_position_world(run.q) * 1e3, tip_position_world(run.q_ref) * 1e3
    for a, arm in enumerate(("left", "right")):
        ax = fig.add_subplot(2, 2, a + 1, projection="3d")
        ax.plot(*pr[:, a].T, color="red", lw=1.5, label="reference")
        ax.plot(*p[:, a].T, color="black", lw=0.8, label="executed")
        step = max(1, len(run.t) // 40)
        w = run.wrench[::step, 6 * a : 6 * a + 3]
        ax.quiver(*p[::step, a].T, *(w.T * 5.0), color="tab:blue", lw=0.6, label="handle force (5 mm/N)")
        ax.set_title(f"{arm} instrument tip ({'with user' if 'with_user' in runs else 'no user'})")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.legend(loc="upper left", fontsize=7)
    ax = fig.add_subplot(2, 1, 2)
    for label, r in runs.items():
        e = np.linalg.norm(tip_position_world(r.q) - tip_position_world(r.q_ref), axis=-1) * 1e3
        for a, arm in enumerate(("left", "right")):
            ax.plot(r.t, e[:, a], lw=0.9, label=f"{arm}, {label.replace('_', ' ')}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tip error (mm)")
    ax.set_title("Tip error of complete guidance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=4)
    return save(fig, path)
