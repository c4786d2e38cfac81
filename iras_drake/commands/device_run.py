"""``iras device-run``: complete guidance against a device (or the emulator), at the wall clock."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from iras_drake.commands import add_link_arguments

NAME = "device-run"
HELP = "replay a scenario's reference on a device at the wall clock; tracking errors and link figures"
DESCRIPTION = (
    "Builds --scenario (default diagrams/complete_guidance.yaml) with station.kind = device at "
    "--endpoint (key: --key-file or $IRAS_DEVICE_KEY), no simulated hand, and runs it for "
    "--duration s paced to the wall clock (optionally at SCHED_FIFO --rt-priority). Prints the "
    "tip errors (mm) over the samples the device vouched for and the link's figures: round trip "
    "(us), jitter, drops and overruns per 10k periods, faults. --record FILE keeps the run as a "
    "trial with the link's figures in its metadata; --meshcat draws the measured pose. The device "
    "moves: nobody at the handles."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_link_arguments(p)
    p.add_argument("--scenario", type=Path, default=None, help="complete-guidance scenario YAML")
    p.add_argument("--duration", type=float, default=5.0, help="seconds (default: %(default)s)")
    p.add_argument("--bound-ms", type=float, default=20.0,
                   help="status watchdog bound, ms (default: %(default)s)")
    p.add_argument("--rt-priority", type=int, default=0,
                   help="SCHED_FIFO priority when permitted, with a 0 us CPU wake-up latency "
                        "request (default 0: off)")
    p.add_argument("--record", type=Path, default=None, help="write the run as a trial file (HDF5)")
    p.add_argument("--meshcat", action="store_true",
                   help="draw the device's measured pose in Meshcat (view only, localhost; URL on stderr)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from iras_drake.config import check_positive
    from iras_drake.diagram import build_diagram
    from iras_drake.errors import ConfigError
    from iras_drake.experiments.device import device_scenario, run_realtime
    from iras_drake.scenario import RecorderConfig, load_scenario, scenarios_dir

    check_positive("--duration", args.duration)
    check_positive("--bound-ms", args.bound_ms)
    sc = load_scenario(args.scenario or scenarios_dir() / "complete_guidance.yaml")
    if sc.kind != "complete_guidance":
        raise ConfigError("iras device-run replays a reference: mode.kind must be complete_guidance",
                          file=args.scenario, field="mode.kind", value=sc.kind)
    sc = device_scenario(sc, args.endpoint, str(args.key_file or ""), status_bound_s=args.bound_ms * 1e-3)
    meta = None
    if args.record is not None:
        from iras_drake.data.trial import TrialMeta

        sc.recorder = sc.recorder or RecorderConfig()
        meta = TrialMeta("device", "unknown", "guidance", 1, sc.recorder.rate_hz)
    meshcat = None
    if args.meshcat:
        import sys

        from iras_drake.diagram.visualizer import local_meshcat

        meshcat = local_meshcat()
        print(f"Meshcat (the device's measured pose): {meshcat.web_url()}", file=sys.stderr, flush=True)
    built = build_diagram(sc, meshcat=meshcat)
    out = run_realtime(built, args.duration, rt_priority=args.rt_priority, record_to=args.record, meta=meta)
    result = {"duration_s": args.duration, "wall_s": out.wall_s, "link": out.link,
              "tip_max_mm": out.errors.tip_max_mm() if out.errors else None,
              "tip_rms_mm": {k: v * 1e3 for k, v in out.errors.tip_rms_m.items()} if out.errors else None,
              "record": str(args.record) if args.record and args.record.exists() else None}
    if args.json:
        print(json.dumps(result))
    else:
        link = out.link
        print(f"tip error max (mm): {result['tip_max_mm']}; rms (mm): {result['tip_rms_mm']}")
        print(f"round trip (us): {link['round_trip_us']}; dropped per 10k {link['dropped_per_10k']:.1f}; "
              f"overruns per 10k {link['overruns_per_10k']:.1f}; faults {link['faults'] or 'none'}")
    return 0 if not out.link.get("faults") else 1
