"""``iras record``: acquisition mode -- record demonstrations on the simulated trainer."""

from __future__ import annotations

import argparse
import json
import sys

from iras_drake.errors import ConfigError

NAME = "record"
MAX_RATE_HZ = 1000.0  # recording faster than the plant's 1 kHz step only repeats samples
MAX_DURATION_S = 3600.0
HELP = "record demonstrations (acquisition mode) from a synthetic surgeon or a person in the browser"
DESCRIPTION = (
    "Acquisition mode (thesis 1.2, 3.2.5): the trainer is passive (no guidance), an operator moves "
    "the instruments, and the recorder samples the plant -- joints (rad, m), velocities, tool-tip "
    "poses, handle wrenches (N, N*m), tool and footswitch -- at --rate Hz into a dataset folder "
    "(one HDF5 trial per demonstration + index.json). --operator synthetic: a synthetic surgeon "
    "(iras_drake.data.synthetic) of --skill performs --task; its hand (a spring-damper at the "
    "handle) pulls the instruments along its plan through the plant's dynamics and friction. "
    "--operator browser: a person drives both instruments from the project's control page (the URL "
    "printed once, with the run's key; a page without the key can watch, not drive; the trainer is "
    "shown in Meshcat, view only): "
    "one slider per joint (deg; translation mm), keys W/S A/D Q/E R/F Z/X for the left arm and "
    "I/K J/L U/O Y/H N/M for the right (pitch, yaw, roll, translation, grasp), tool sliders, "
    "Space toggles the footswitch, buttons start/stop a trial and quit. --operator gamepad: the "
    "same channel and key, from the gamepad page (the browser's Gamepad API): sticks move pitch and "
    "yaw of both instruments, triggers their grasp, D-pad and face buttons translation and roll, "
    "Start/Back start and stop a trial (iras_drake.operator.gamepad). Runs in real time."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options."""
    parser.add_argument("--operator", choices=["synthetic", "browser", "gamepad"], default="synthetic",
                        help="who operates (default synthetic)")
    parser.add_argument("--out", required=True, help="dataset folder (created if needed)")
    parser.add_argument("--rate", type=float, default=100.0, help="recording rate, Hz (default 100)")
    parser.add_argument("--subject", default=None, help="subject label (default: S or P1)")
    parser.add_argument("--trials", type=int, default=None,
                        help="number of trials (synthetic, default 1; browser: at most, default until Quit)")
    g = parser.add_argument_group("synthetic operator")
    g.add_argument("--task", default=None,
                   help="synthetic: cholecystectomy, tissue_division (default) or clip_deployment; "
                        "browser: a label (default free)")
    g.add_argument("--skill", type=float, default=0.8, help="synthetic: skill 0 (novice) .. 1 (expert)")
    g.add_argument("--seed", type=int, default=0, help="synthetic: subject seed")
    g.add_argument("--scenario", default=None,
                   help="synthetic: an acquisition scenario YAML (mode: {kind: acquisition}, e.g. with a "
                        "patient; "
                        "default diagrams/acquisition.yaml); --via and --rate override its hold and recorder")
    g.add_argument("--duration", type=float, default=None, help="synthetic: record at most this long, s")
    g.add_argument("--via", choices=["diagram", "fast"], default="diagram",
                   help="synthetic: 'diagram' = the trainer held in its passive mode (force control, "
                        "friction compensation, supervisor; about 5x slower than real time on 2 busy "
                        "cores), 'fast' = unpowered, gravity held perfectly (acquisition.hold)")
    b = parser.add_argument_group("browser operator")
    b.add_argument("--port", type=int, default=7000, help="browser: Meshcat port (view only; default 7000)")
    b.add_argument("--control-port", type=int, default=0,
                   help="browser: port of the control page (default: any free port; the URL with the "
                        "run's key is printed once)")
    b.add_argument("--host", default=None,
                   help="browser: host of Meshcat and the control page (default 127.0.0.1; another host is "
                        "reachable from other machines and is printed with a warning)")
    b.add_argument("--trial-seconds", type=float, default=None, help="browser: end each trial after s")
    b.add_argument("--session-seconds", type=float, default=None, help="browser: end the session after s")
    b.add_argument("--auto-start", action="store_true", help="browser: start the first trial at once")
    b.add_argument("--skill-level", default="unknown", help="browser: skill label stored with the trials")
    b.add_argument("--no-realtime", action="store_true",
                   help="browser: do not pace the simulation to the wall clock (headless/scripted runs)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Record."""
    import math

    from iras_drake.data.dataset import Dataset

    if not (math.isfinite(args.rate) and 0 < args.rate <= MAX_RATE_HZ):
        raise ConfigError(f"must be a number in (0, {MAX_RATE_HZ:g}] Hz (the plant steps at 1 kHz)",
                          field="--rate", value=args.rate)
    if args.trials is not None and not 1 <= args.trials <= 10000:
        raise ConfigError("must be in [1, 10000]", field="--trials", value=args.trials)
    for name in ("duration", "trial_seconds", "session_seconds"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and 0 < v <= MAX_DURATION_S):
            raise ConfigError(f"must be a number in (0, {MAX_DURATION_S:g}] s",
                              field="--" + name.replace("_", "-"), value=v)
    for name in ("port", "control_port"):
        v = getattr(args, name)
        if not 0 <= v <= 65535:
            raise ConfigError("must be a port number in [0, 65535]", field="--" + name.replace("_", "-"),
                              value=v)
    ds = Dataset(args.out, create=True)
    if args.operator == "synthetic":
        written = _synthetic(args, ds)
    else:
        written = _browser(args, ds)
    entries = [e for e in ds.entries if any(str(w).endswith(e["file"]) for w in written)]
    if args.json:
        print(json.dumps({"dataset": args.out, "operator": args.operator, "trials": entries}))
    else:
        for e in entries:
            print(f"{e['file']}: {e['n_frames']} frames at {e['rate_hz']:g} Hz, {e['duration_s']:.2f} s")
    return 0


def _synthetic(args, ds) -> list:
    from iras_drake.data.synthetic import TASKS, generate_trial, make_profile
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.acquisition import acquire, acquisition_scenario
    from iras_drake.progress import stages

    args.task = args.task or "tissue_division"
    if args.task not in TASKS:
        raise ConfigError(f"--task = {args.task!r}: the synthetic surgeon knows {sorted(TASKS)}")
    if not 0.0 <= args.skill <= 1.0:
        raise ConfigError(f"--skill = {args.skill!r}: must be in [0, 1]")
    prof = make_profile(args.subject or "S", args.skill, args.seed)
    base = None
    if args.scenario:
        from iras_drake.scenario import load_scenario

        base = load_scenario(args.scenario)
    hold = "passive_mode" if args.via == "diagram" else "gravity_off"
    built = build_diagram(acquisition_scenario(args.rate, hold, base))
    written = []
    args.trials = args.trials or 1
    for i in range(args.trials):
        plan = generate_trial(args.task, prof, i, 100.0)
        plan.meta.trial_number = ds.next_trial_number(plan.meta.subject, plan.meta.task)
        path = ds.path_for(plan.meta)
        path.parent.mkdir(parents=True, exist_ok=True)

        shown = stages(f"trial {i + 1}/{args.trials}")
        p = acquire(built, plan, path, duration_s=args.duration,
                    progress=lambda t, total, shown=shown: shown(f"{t:.0f}/{total:.0f} s simulated",
                                                                 t / total))
        ds.register(p)
        written.append(p)
    return written


def _browser(args, ds) -> list:
    from iras_drake.diagram.visualizer import local_meshcat
    from iras_drake.experiments.browser import run_browser_session
    from iras_drake.operator.browser_teleop import teleop_channel
    from iras_drake.web.control import ControlServer

    meshcat = local_meshcat(args.port, args.host)
    channel = teleop_channel()
    page = {}
    if args.operator == "gamepad":  # the hand-held operator: the same channel, the gamepad page
        from iras_drake.operator.gamepad import gamepad_page

        page = gamepad_page()
    with ControlServer(channel, host=args.host, port=args.control_port, title="iras record",
                       **page) as server:
        # the only place the run's secret appears: the terminal, once
        print(f"drive the instruments from {server.url()}", file=sys.stderr, flush=True)
        print(f"(view only, no key: {server.base_url()} ; the trainer in Meshcat: {meshcat.web_url()})",
              file=sys.stderr, flush=True)
        return run_browser_session(channel, ds, args.subject or "P1", task=args.task or "free",
                                   skill_level=args.skill_level, rate_hz=args.rate, max_trials=args.trials,
                                   max_trial_s=args.trial_seconds, session_s=args.session_seconds,
                                   auto_start=args.auto_start, realtime=not args.no_realtime,
                                   log=lambda m: print(m, file=sys.stderr), meshcat=meshcat)
