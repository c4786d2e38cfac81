"""``iras demo``: complete guidance of the built-in two-arm trajectory, without and with a user."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "demo"
HELP = "the trainer's tracking test (Table 3-2) and a short training session, shown in Meshcat"
DESCRIPTION = (
    "Two parts, no files needed. (1) The 3.4.1 experiment: the robot replays a built-in two-arm "
    "trajectory spanning about 0.2 x 0.2 x 0.2 m with the computed-torque controller (eq 3.9), once "
    "with nobody at the handles and once with a simulated user holding them; prints the maximum "
    "error per joint (deg; translation mm) and tip (mm) beside the thesis' Table 3-2 and writes a "
    "PNG plot. (2) The short version of `iras session`: learn the built-in expert's skill, then one "
    "guided replay of it and one practice run of a simulated trainee with intention-aware haptic "
    "cues on the virtual patient; prints the figures and writes the evaluation report. Both parts "
    "are drawn in Meshcat (its URL printed while it is served) and saved as self-contained HTML "
    "replays in --out; in an "
    "interactive terminal Meshcat keeps serving until Ctrl-C (--no-serve exits at once)."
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
    p.add_argument("--host", default=None,
                   help="Meshcat host (default 127.0.0.1; another host is reachable from other machines)")
    p.add_argument("--part", choices=("all", "tracking", "session"), default="all",
                   help="run only the tracking experiment or only the short session (default: all)")
    p.add_argument("--trainee-skill", type=float, default=0.5,
                   help="skill of the simulated trainee in the session part, 0..1 (default: 0.5)")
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
    from iras_drake.config import check, check_positive
    from iras_drake.scenario import Scenario, load_scenario

    check_positive("--duration", args.duration)
    check(args.duration > 4.0, "--duration", args.duration, "must be > 4 s (2 s ramps at each end)")
    check(0.0 <= args.trainee_skill <= 1.0, "--trainee-skill", args.trainee_skill, "must be in [0, 1]")
    scenario = load_scenario(args.scenario) if args.scenario else Scenario()
    scenario.trajectory.duration_s = args.duration
    args.out.mkdir(parents=True, exist_ok=True)

    meshcat = None
    if not args.no_meshcat:
        from iras_drake.diagram.visualizer import local_meshcat

        meshcat = local_meshcat(host=args.host)
    serving = meshcat is not None and not args.no_serve and sys.stdin.isatty() and sys.stdout.isatty()
    if serving:  # a live URL only while this process serves it
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr, flush=True)
    from iras_drake.threads import pinned

    figs: dict = {"files": {}}
    with pinned():  # one BLAS thread for the learning and evaluation fits (2 spin-waiting ones cost CPU)
        if args.part in ("all", "tracking"):
            figs.update(_tracking(args, scenario, meshcat))
        if args.part in ("all", "session"):
            figs["session"] = _session(args, meshcat, serving)
    if args.json:
        print(json.dumps(figs))
    if meshcat is not None and not serving:
        replays = sorted(str(p) for p in args.out.rglob("*.html"))
        print(f"replays (open in a browser, press play in the Animation panel): {', '.join(replays)}",
              file=sys.stderr)
    if serving:
        print(f"Meshcat: {meshcat.web_url()}  (press play in the Animation panel)", file=sys.stderr)
        print("serving Meshcat; press Ctrl-C to stop", file=sys.stderr, flush=True)
        try:
            import time

            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            print("", file=sys.stderr)
    return 0


def _tracking(args, scenario, meshcat) -> dict:
    from iras_drake.experiments.guidance import guidance_experiment
    from iras_drake.plots import guidance_figure

    print(f"[1/2] complete guidance of the built-in trajectory, {args.duration:.0f} s, without and with "
          "a user ...", file=sys.stderr, flush=True)
    runs = guidance_experiment(scenario, meshcat=meshcat)
    plot = guidance_figure(runs, args.out / "guidance.png")
    figs = figures(runs)
    figs["files"] = {"plot": str(plot)}
    if meshcat is not None:
        html = args.out / "replay.html"
        html.write_text(meshcat.StaticHtml())
        figs["files"]["replay_html"] = str(html)
    if not args.json:
        print(_table(runs))
        print(f"\npeak handle force with user: {figs['peak_handle_force_n']['with_user']:.2f} N "
              f"(thesis: 3.6 N); real-time factor: "
              + ", ".join(f"{k.replace('_', ' ')} {v:.1f}x" for k, v in figs["rtf"].items()))
        print(f"plot: {plot}")
        if meshcat is not None:
            print(f"replay: {figs['files']['replay_html']} (a self-contained page: open it in any browser)")
    return figs


def _session(args, meshcat, serving: bool) -> dict:
    from iras_drake.experiments.session import SessionConfig, run_session

    print("[2/2] short training session: learn the expert, one guided replay, one practice run with "
          "intention-aware cues ...", file=sys.stderr, flush=True)
    cfg = SessionConfig(out=str(args.out / "session"), trainee_skill=args.trainee_skill, familiarisation=0,
                        cycles=1, tests=0, evaluate_phases=("practice",), meshcat=meshcat is not None)
    # not served: nobody sees the live drawing, and the replay records the guided trial only
    res = run_session(cfg, meshcat=meshcat, draw_unrecorded=serving)
    figs = res.figures
    if not args.json:
        print(f"\nshort session ({figs['trials']} trials, {figs['session_s']:.0f} s):")
        for phase, dev in figs["deviation_mm"].items():
            print(f"  mean tip deviation from the expert model, {phase}: {dev:.1f} mm")
        print(f"  largest cue force: {figs['max_cue_force_n']:.2f} N (bound "
              f"{figs.get('cue_bound_n', 3.0):.1f} N)")
        print(f"report: {figs['report']}")
        if figs.get("replay_html"):
            print(f"replay: {figs['replay_html']}")
    return figs
