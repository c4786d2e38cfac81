"""Benchmark: the host Diagram against ``iras device-emulator`` over loopback, on this machine.

Runs, in one go: (1) complete guidance of the built-in trajectory (no user, the 3.4.1 test) for
``--duration`` s at the wall clock against the emulator (1 kHz link), and the same scenario in
process as the baseline; (2) ``--repeats`` times, the emulator killed while the host drives it:
time until the host faults (its status watchdog) and commands the hold; (3) ``--repeats`` times, a
host process killed while driving the emulator: time from its last command until the emulator
brakes (its command watchdog). Both watchdogs have the default bound (20 ms). Both ends run at
SCHED_FIFO priority ``--rt-priority`` when permitted (0: normal priority); with ``--busy-wait`` the
free-running emulator of (1) and (4) polls for commands between its ticks (``iras device-emulator
--busy-wait``) at normal priority instead (on this 2-core machine it then competes with the host's
Diagram for the second core).

What ``round_trip_us`` measures: (4) the link itself, ``HostLink.step`` at 1 kHz holding the arms
against gravity for 3 s, waiting up to 0.8 ms for each answer: per command, the host's monotonic
clock from just before the command frame is handed to ZeroMQ (``HostLink._send``: encoded, then
``send``) to the moment the host decodes the status that echoes that command's sequence
(``HostLink._take``), the host running as a session's device trial does (real-time priority with
its wake-up latency request, no garbage-collector pauses). It spans host encode + ZeroMQ/CURVE send
+ loopback TCP + the emulator's receive, decode and answer (the plant steps right after the answer
is sent; the emulator's own tick steps it only when no command came for a period, so it does not
fall on a command) + the way back and the host's decode. (4b), printed to stderr: the same link
against an emulator that polls between its ticks (``--busy-wait``, at normal priority). The
Diagram's run (1) does not wait for its answers (``reply_wait_s`` 0: it takes each at the next
period), so its own round-trip figures, printed to stderr, are upper bounds that include up to one
period.

Last line, one JSON object: ``round_trip_us`` {p50, p99, max} over the run's commands,
``dropped_per_10k``, ``tip_error_mm`` {in_process, device, device_lockstep} (maximum over both
arms, as Table 3-2 reports; ``device_lockstep``: run (1) again against ``iras device-emulator
--lockstep``, whose plant steps one period per command: the same closed loop as in process, at
whatever pace the host keeps), ``watchdog_fault_ms`` and ``brake_ms`` (the worst of the
repeats), ``overruns_per_10k`` (host periods started more than one period behind the wall
clock). Targets: p99 <= 500 us, watchdog_fault_ms and brake_ms <= bound + 10, dropped_per_10k <= 1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HOST_SCRIPT = r"""
import sys, time, numpy as np
from iras_drake.device.host import DeviceLinkConfig, HostLink
from iras_drake.device.realtime import realtime_priority
from iras_drake.device.transport import DeviceClient, load_key
from iras_drake.systems.device_station import model_plant
from iras_drake.systems.force_controller import PlantModel
ep, key, prio = sys.argv[1], sys.argv[2], int(sys.argv[3])
plant, perm = model_plant()
model = PlantModel(plant, perm)
link = HostLink(DeviceClient(ep, load_key(key)), DeviceLinkConfig(endpoint=ep, status_bound_s=1.0))
with realtime_priority(prio):
    s = link.start()
    print("driving", flush=True)
    t0 = time.perf_counter()
    i = 0
    while True:
        i += 1
        s = link.step(model.gravity_hold(s.position)) or s
        d = t0 + i * 1e-3 - time.perf_counter()
        if d > 0:
            time.sleep(d)
"""


RUNNING: list = []  # emulators started here, stopped on the way out whatever happens


class Emulator:
    def __init__(self, key: str, prio: int, *extra: str) -> None:
        cmd = [sys.executable, "-m", "iras_drake.cli", "device-emulator", "--endpoint", "tcp://127.0.0.1:0",
               "--key-file", key, "--rt-priority", str(prio), *extra]
        self.proc = subprocess.Popen(cmd,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        RUNNING.append(self)
        self.events: list[dict] = []
        ready = threading.Event()

        def read():
            for line in self.proc.stdout:
                self.events.append(json.loads(line))
                ready.set()
        threading.Thread(target=read, daemon=True).start()
        if not ready.wait(120):
            raise RuntimeError("emulator did not start")
        self.endpoint = self.events[0]["endpoint"]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(20)


def bare_link(hl, model, prio: int) -> dict:
    """3 s of ``hl.step`` at 1 kHz holding the arms against gravity; the link's report. The host
    runs as a session's device trial does: at ``prio``, no garbage-collector pauses."""
    from iras_drake.device.realtime import no_gc_pauses, realtime_priority

    with realtime_priority(prio), no_gc_pauses():
        s = hl.start()
        t0 = time.perf_counter()
        for i in range(1, 3001):
            s = hl.step(model.gravity_hold(s.position)) or s
            d = t0 + i * 1e-3 - time.perf_counter()
            if d > 0:
                time.sleep(d)
    out = hl.report()
    hl.client.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="tracking run, s (default 10: 10k periods)")
    ap.add_argument("--repeats", type=int, default=5, help="kills of each kind (default 5)")
    ap.add_argument("--rt-priority", type=int, default=10, help="SCHED_FIFO priority when permitted (0: off)")
    ap.add_argument("--busy-wait", action="store_true",
                    help="the free-running emulator of (1) and (4) polls between its ticks (`iras "
                         "device-emulator --busy-wait`, at normal priority)")
    args = ap.parse_args()
    repo = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(repo))
    os.environ["PYTHONPATH"] = str(repo) + os.pathsep + os.environ.get("PYTHONPATH", "")

    from iras_drake.device.host import DeviceLinkConfig, HostFault, HostLink
    from iras_drake.device.realtime import realtime_priority
    from iras_drake.device.transport import DeviceClient, load_key, write_key
    from iras_drake.diagram import build_diagram
    from iras_drake.experiments.device import device_scenario, run_realtime
    from iras_drake.experiments.guidance import run_guidance
    from iras_drake.scenario import load_scenario, scenarios_dir

    tmp = Path(tempfile.mkdtemp(prefix="iras_device_bench_"))
    key = str(tmp / "device.key")
    write_key(key)
    sc = load_scenario(scenarios_dir() / "complete_guidance.yaml")
    sc.hand.mode = "none"
    load0 = os.getloadavg()

    # the free-running emulator of (1) and (4): sleeping at rt priority, or polling at normal priority
    # (a real-time thread that polls would starve ZeroMQ's I/O threads)
    free = (0, "--busy-wait") if args.busy_wait else (args.rt_priority,)

    # (1) tracking at the wall clock against the emulator; the in-process run as the baseline
    emu = Emulator(key, *free)
    built = build_diagram(device_scenario(sc, emu.endpoint, key))
    dev = run_realtime(built, args.duration, rt_priority=args.rt_priority)
    emu.stop()
    ref = run_guidance(build_diagram(sc), args.duration)
    link = dev.link
    print(f"tracking {args.duration:.0f} s: link {json.dumps(link)}", file=sys.stderr)
    print(f"tip rms mm: device {dev.errors.tip_rms_m}, in process {ref.errors.tip_rms_m}", file=sys.stderr)

    # (1b) the same against the emulator in lockstep (one plant period per command, after its answer)
    emu = Emulator(key, args.rt_priority, "--lockstep")
    built = build_diagram(device_scenario(sc, emu.endpoint, key))
    lock = run_realtime(built, args.duration, rt_priority=args.rt_priority)
    emu.stop()
    print(f"lockstep {args.duration:.0f} s: wall {lock.wall_s:.2f} s, tip rms mm {lock.errors.tip_rms_m}, "
          f"link {json.dumps(lock.link)}", file=sys.stderr)

    # (2) the device dies while the host drives it (holding the arms against gravity)
    from iras_drake.systems.device_station import model_plant
    from iras_drake.systems.force_controller import PlantModel

    model = PlantModel(*model_plant())

    # (4) the bare link: the same host loop without the Diagram, 3 s at 1 kHz
    emu = Emulator(key, *free)
    hl = HostLink(DeviceClient(emu.endpoint, load_key(key)),
                  DeviceLinkConfig(endpoint=emu.endpoint, reply_wait_s=0.0008))
    bare = bare_link(hl, model, args.rt_priority)
    emu.stop()
    print(f"the link (no Diagram), 3 s: round trip us {bare['round_trip_us']}, late {bare['late']}, "
          f"faults {bare['faults']}", file=sys.stderr)
    if not args.busy_wait:  # (4b) the same against a polling emulator (stderr only)
        emu = Emulator(key, 0, "--busy-wait")
        poll = bare_link(HostLink(DeviceClient(emu.endpoint, load_key(key)),
                                  DeviceLinkConfig(endpoint=emu.endpoint, reply_wait_s=0.0008)),
                         model, args.rt_priority)
        emu.stop()
        print(f"the link against a polling emulator (--busy-wait), 3 s: round trip us "
              f"{poll['round_trip_us']}, late {poll['late']}, faults {poll['faults']}", file=sys.stderr)
    fault_ms = []
    for _ in range(args.repeats):
        emu = Emulator(key, args.rt_priority)
        hl = HostLink(DeviceClient(emu.endpoint, load_key(key)), DeviceLinkConfig(endpoint=emu.endpoint))
        with realtime_priority(args.rt_priority):
            s = hl.start()
            t0, i, killed = time.perf_counter(), 0, None
            while hl.ok and i < 5000:
                i += 1
                if i == 300:
                    emu.proc.kill()
                    killed = time.monotonic_ns()
                s = hl.step(model.gravity_hold(s.position)) or s
                d = t0 + i * 1e-3 - time.perf_counter()
                if d > 0:
                    time.sleep(d)
        assert hl.fault & HostFault.STATUS_LATE and killed is not None, hl.report()
        fault_ms.append((hl.fault_ns - killed) * 1e-6)
        hl.client.close()
        emu.stop()
    print(f"watchdog fault after the device died, ms: {np.round(fault_ms, 2).tolist()}", file=sys.stderr)

    # (3) the host dies while driving the device
    emu = Emulator(key, args.rt_priority)
    brake_ms = []
    for _ in range(args.repeats):
        n0 = len([e for e in emu.events if e["event"] == "brake"])
        host = subprocess.Popen([sys.executable, "-c", HOST_SCRIPT, emu.endpoint, key, str(args.rt_priority)],
                                stdout=subprocess.PIPE, text=True)
        assert host.stdout.readline().strip() == "driving"
        time.sleep(0.3)
        host.kill()
        host.wait()
        time.sleep(0.2)
        late = [e for e in emu.events[n0:] if e["event"] == "brake" and "no command" in e["why"]]
        assert late, emu.events[-3:]
        brake_ms.append(late[0]["command_age_ms"])
    emu.stop()
    print(f"brake after the host died, ms (command age at the brake): {np.round(brake_ms, 2).tolist()}",
          file=sys.stderr)
    print(f"load average before {load0}, after {os.getloadavg()}; rt priority granted: "
          f"{link.get('rt_priority')}", file=sys.stderr)
    tip = {"in_process": max(ref.errors.tip_max_mm().values()),
           "device": max(dev.errors.tip_max_mm().values()),
           "device_lockstep": max(lock.errors.tip_max_mm().values())}
    print(json.dumps({
        "round_trip_us": bare["round_trip_us"],
        "dropped_per_10k": link["dropped_per_10k"],
        "tip_error_mm": tip,
        "watchdog_fault_ms": float(max(fault_ms)),
        "brake_ms": float(max(brake_ms)),
        "overruns_per_10k": link["overruns_per_10k"],
    }))


if __name__ == "__main__":
    try:
        main()
    finally:
        for emu in RUNNING:
            if emu.proc.poll() is None:
                emu.proc.kill()
