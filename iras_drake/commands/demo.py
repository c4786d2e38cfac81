"""``iras demo``: complete guidance of the built-in two-arm trajectory, without and with a user."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "demo"
HELP = "replay the built-in trajectory in complete guidance (no user / with user), show it in Meshcat"
DESCRIPTION = (
    "The 3.4.1 experiment of the thesis on the simulated trainer: the robot replays a built-in "
    "two-arm trajectory spanning about 0.2 x 0.2 x 0.2 m with the computed-torque controller "
    "(eq 3.9), once with nobody at the handles and once with a simulated user holding them. Prints "
    "the maximum error per joint (deg; translation mm) and tip (mm) beside the thesis' Table 3-2, "
    "writes an HTML replay and a PNG plot to --out, and serves the replay in Meshcat until Ctrl-C "
    "(only in an interactive terminal; --no-serve exits at once). Needs no files."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("iras_out/demo"),
                   help="output folder for replay.html and guidance.png (default: %(default)s)")
    p.add_argument("--duration", type=float, default=20.0,
                   help="length of the built-in trajectory, s (default: %(default)s)")
    p.add_argument("--scenario", type=Path, default=None,
                   help="a scenario YAML to start from (default: diagrams/complete_guidance.yaml "
                        "settings built in)")
    p.add_argument("--no-serve", action="store_true", help="do not keep serving Meshcat; exit when done")
    p.add_argument("--no-meshcat", action="store_true", help="do not start Meshcat at all")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def _table(runs) -> str:
    from iras_drake.conventions import ARMS
    from iras_drake.trainer.tracking import TABLE_3_2, THESIS_TIP_ERROR_MM

    lines = ["Maximum positional error of each joint (cf. thesis Table 3-2; thesis figures with user)",
             f"{'joint':<18}" + "".join(f"{f'{arm} {lab}':>18}" for lab in runs for arm in ARMS)
             + f"{'thesis L':>10}{'thesis R':>10}"]
    shown = {lab: r.errors.joint_max_display() for lab, r in runs.items()}
    for j, unit in (("pitch", "deg"), ("yaw", "deg"), ("roll", "deg"), ("translation", "mm"),
                    ("grasp", "deg")):
        row = f"{j + ' (' + unit + ')':<18}"
        row += "".join(f"{shown[lab][arm][j]:>18.4f}" for lab in runs for arm in ARMS)
        th = [TABLE_3_2[arm].get(j) for arm in ARMS]
        row += "".join(f"{v:>10.3f}" if v is not None else f"{'-':>10}" for v in th)
        lines.append(row)
    row = f"{'tip (mm)':<18}" + "".join(
        f"{runs[lab].errors.tip_max_mm()[arm]:>18.3f}" for lab in runs for arm in ARMS)
    lines.append(row + "".join(f"{THESIS_TIP_ERROR_MM['with_user'][arm]:>10.2f}" for arm in ARMS))
    return "\n".join(lines)


def figures(runs) -> dict:
    """The demo's figures as a JSON-able dict (units in the key names)."""
    return {
        "tip_error_mm": {lab: r.errors.tip_max_mm() for lab, r in runs.items()},
        "joint_error_max": {lab: r.errors.joint_max for lab, r in runs.items()},
        "joint_error_max_units": "rad (translation: m)",
        "peak_handle_force_n": {lab: float(abs(r.wrench[:, [0, 1, 2, 6, 7, 8]]).max())
                                for lab, r in runs.items()},
        "rtf": {lab: r.rtf for lab, r in runs.items()},
    }


def run(args: argparse.Namespace) -> int:
    from iras_drake.config import check_positive
    from iras_drake.scenario import Scenario, load_scenario

    check_positive("--duration", args.duration)
    scenario = load_scenario(args.scenario) if args.scenario else Scenario()
    scenario.trajectory.duration_s = args.duration
    if args.duration <= 4.0:
        raise ValueError(f"--duration = {args.duration}: must be > 4 s (2 s ramps at each end)")
    args.out.mkdir(parents=True, exist_ok=True)

    from iras_drake.guidance import guidance_experiment
    from iras_drake.plots import guidance_figure

    meshcat = None
    if not args.no_meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost", port=None))
    print(f"simulating {args.duration:.1f} s of complete guidance twice (no user, with user) ...",
          file=sys.stderr, flush=True)
    runs = guidance_experiment(scenario, meshcat=meshcat)
    plot = guidance_figure(runs, args.out / "guidance.png")
    html = None
    if meshcat is not None:
        html = args.out / "replay.html"
        html.write_text(meshcat.StaticHtml())
    figs = figures(runs)
    figs["files"] = {"plot": str(plot), "replay_html": str(html) if html else None}
    if args.json:
        print(json.dumps(figs))
    else:
        print(_table(runs))
        print(f"\npeak handle force with user: {figs['peak_handle_force_n']['with_user']:.2f} N "
              f"(thesis: 3.6 N); real-time factor: "
              + ", ".join(f"{k.replace('_', ' ')} {v:.1f}x" for k, v in figs["rtf"].items()))
        print(f"plot: {plot}")
        if html:
            print(f"replay: {html} (a self-contained page: open it in any browser)")
    if meshcat is not None:
        print(f"Meshcat: {meshcat.web_url()}  (the 'with user' run; press play in the Animation panel)",
              file=sys.stderr)
        if not args.no_serve and sys.stdin.isatty() and sys.stdout.isatty():
            print("serving Meshcat; press Ctrl-C to stop", file=sys.stderr, flush=True)
            try:
                import time

                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                print("", file=sys.stderr)
    return 0
