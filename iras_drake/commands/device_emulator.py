"""``iras device-emulator``: the trainer's plant as a device in its own process."""

from __future__ import annotations

import argparse
import json
import signal
from pathlib import Path

from iras_drake.commands import add_link_arguments

NAME = "device-emulator"
HELP = "run the trainer's plant, friction and sensors as a device speaking the device protocol"
DESCRIPTION = (
    "Binds --endpoint (tcp://127.0.0.1:PORT or ipc://PATH; port 0 picks a free one) with CURVE "
    "authentication from the device key (--key-file, or $IRAS_DEVICE_KEY; --new-key writes a new "
    "key file, readable by its owner only, and uses it). Steps the trainer of --scenario (plant, "
    "friction, encoders, force sensors; start pose: the scenario's reference start) paced to the "
    "wall clock, answers every command with a status and brakes to its hold when commands are "
    "late beyond --bound-ms. With --lockstep the plant instead steps one period per effort command, "
    "right after answering it (the host then waits for each answer: a loaded host slows the emulated "
    "world rather than staling its commands; for tests and comparisons, not what hardware "
    "does). Prints one JSON object a line: 'listening' (with the endpoint), "
    "'brake' events and a 'summary' when stopped (SIGINT/SIGTERM or --duration). The emulated "
    "world: --presence-off-after, --footswitch-after, --estop-after (s after the first effort "
    "command); --emulator-inputs accepts the emulator-only inputs from the host (a stand-in hand's "
    "force, a trial's start pose, presence, pedal, e-stop; a real device refuses them). See "
    "docs/architecture.md, section 'Device interface'."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_link_arguments(p)
    p.add_argument("--new-key", type=Path, default=None, help="write a new device key here and use it")
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario YAML for plant, sensors and start pose (default: built-in settings)")
    p.add_argument("--rate", type=float, default=1000.0,
                   help="physics and watchdog rate, Hz (default: %(default)s)")
    p.add_argument("--time-step", type=float, default=None,
                   help="the emulated plant's time step, s (default: the scenario's plant.time_step_s)")
    p.add_argument("--bound-ms", type=float, default=20.0,
                   help="command watchdog bound, ms (default: %(default)s)")
    p.add_argument("--effort-limit", type=float, default=30.0,
                   help="the device's own effort limit per joint, N*m or N (default: %(default)s)")
    p.add_argument("--lockstep", action="store_true",
                   help="step the plant one period per effort command, after answering it "
                        "(default: free-running at the wall clock, as hardware)")
    p.add_argument("--busy-wait", action="store_true",
                   help="poll for commands between ticks instead of sleeping (one core busy; a firmware "
                        "loop polls too, and a sleeping process wakes late on a loaded or virtual machine)")
    p.add_argument("--unhomed", action="store_true", help="report the device as not homed")
    p.add_argument("--broken", default="", choices=("", "no_watchdog", "wrong_version", "ignore_limits"),
                   help="a deliberately non-conforming device, to test the conformance check")
    p.add_argument("--emulator-inputs", action="store_true",
                   help="accept the emulator-only inputs (stand-in hand, start pose, switches) from the host")
    p.add_argument("--presence-off-after", type=float, default=None, metavar="S",
                   help="both hands leave the handles S s after the first effort command")
    p.add_argument("--footswitch-after", type=float, default=None, metavar="S",
                   help="the pedal is pressed S s after the first effort command")
    p.add_argument("--estop-after", type=float, default=None, metavar="S",
                   help="the e-stop is pressed S s after the first effort command")
    p.add_argument("--rt-priority", type=int, default=0,
                   help="run at SCHED_FIFO priority 1-99 when permitted, holding a 0 us CPU wake-up "
                        "latency request meanwhile (default: 0, normal priority)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")


def run(args: argparse.Namespace) -> int:
    from iras_drake.config import check_positive
    from iras_drake.device.emulator import DeviceConfig, DeviceCore, json_events, serve
    from iras_drake.device.transport import DeviceServer, load_key, write_key
    from iras_drake.diagram import reference_trajectory
    from iras_drake.scenario import Scenario, load_scenario
    from iras_drake.systems.device_plant import EmulatedTrainer

    check_positive("--rate", args.rate)
    check_positive("--bound-ms", args.bound_ms)
    check_positive("--effort-limit", args.effort_limit)
    for flag in ("presence_off_after", "footswitch_after", "estop_after"):
        if getattr(args, flag) is not None and not getattr(args, flag) >= 0:
            from iras_drake.errors import ConfigError

            raise ConfigError("must be >= 0 (s)", field="--" + flag.replace("_", "-"),
                              value=getattr(args, flag))
    if args.new_key is not None:
        write_key(args.new_key)
        args.key_file = args.new_key
    key = load_key(args.key_file)
    sc = load_scenario(args.scenario) if args.scenario else Scenario()
    if args.time_step is not None:
        from iras_drake.trainer.config import PlantConfig

        sc.plant = PlantConfig(**{**sc.plant.__dict__, "time_step_s": args.time_step})
    traj = getattr(sc, "trajectory", None) or Scenario().trajectory  # a mode without one: the default's
    # the stand-in for the person (emulator inputs only): the scenario's hand, pulled to the host's intent
    hand = sc.hand if args.emulator_inputs else None
    plant = EmulatedTrainer(sc.plant, sc.sensors, reference_trajectory(traj).q[0], args.rate, hand)
    emit = json_events()
    cfg = DeviceConfig(args.rate, args.bound_ms * 1e-3, args.effort_limit, not args.unhomed, args.lockstep,
                       broken=args.broken, emulator_inputs=args.emulator_inputs,
                       presence_off_after_s=args.presence_off_after, footswitch_after_s=args.footswitch_after,
                       estop_after_s=args.estop_after)
    core = DeviceCore(plant, cfg, events=emit)
    import zmq

    server = DeviceServer(args.endpoint, key, zmq.Context())  # its I/O thread exists now
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    from iras_drake.device.realtime import realtime_priority

    try:
        with realtime_priority(args.rt_priority) as rt:
            emit({"event": "listening", "endpoint": server.endpoint, "homed": cfg.homed,
                  "bound_ms": args.bound_ms, "broken": args.broken, "rt_priority": rt,
                  "emulator_inputs": cfg.emulator_inputs, "lockstep": cfg.lockstep,
                  "busy_wait": args.busy_wait})
            serve(server, core, stop=lambda: bool(stopping), duration_s=args.duration,
                  busy_wait=args.busy_wait)
    finally:
        server.close()
        print(json.dumps({"event": "summary", **core.counts, "fault": int(core.fault)}), flush=True)
    return 0
