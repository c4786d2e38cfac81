"""``iras device-check``: the conformance check of a device (or of the emulator)."""

from __future__ import annotations

import argparse
import json
import time

from iras_drake.commands import add_link_arguments

NAME = "device-check"
HELP = "check that a device speaks the device protocol: every message and fault"
DESCRIPTION = (
    "Connects to --endpoint with the device key (--key-file or $IRAS_DEVICE_KEY) and runs every "
    "check of docs/architecture.md ('Device interface'): handshake, status fields and echo, status "
    "sequence, homing, hold and effort modes, the effort limit, the command watchdog (--bound-ms), "
    "clearing faults, refusal of a command of another version, with NaN, out of sequence, and of "
    "a client without the key; --profile device (a trainer) also checks that the emulator-only "
    "inputs are refused, --profile emulator (iras device-emulator --emulator-inputs) that each acts "
    "(presence, pedal, e-stop, start pose). Prints one line per check; exit 0 when all pass, 1 otherwise. "
    "Do not run it against a trainer with anyone at the handles: it commands small efforts."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_link_arguments(p)
    p.add_argument("--bound-ms", type=float, default=20.0,
                   help="the device's command watchdog bound to check, ms (default: %(default)s)")
    p.add_argument("--timeout-ms", type=float, default=500.0,
                   help="how long to wait for each answer, ms (default: %(default)s)")
    p.add_argument("--profile", choices=("device", "emulator"), default="device",
                   help="device: a trainer (emulator inputs refused); emulator: they act "
                   "(default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")


def run(args: argparse.Namespace) -> int:
    from iras_drake.config import check_positive
    from iras_drake.device.conformance import run_checks
    from iras_drake.device.transport import DeviceClient, check_endpoint, load_key, new_key

    check_positive("--bound-ms", args.bound_ms)
    check_positive("--timeout-ms", args.timeout_ms)
    check_endpoint(args.endpoint)
    key = load_key(args.key_file)
    client = DeviceClient(args.endpoint, key)
    stranger = DeviceClient(args.endpoint, new_key())
    time.sleep(0.1)  # let the CURVE handshake finish
    try:
        results = run_checks(client, args.bound_ms * 1e-3, args.timeout_ms * 1e-3, stranger, args.profile)
    finally:
        client.close()
        stranger.close()
    passed = all(r.passed for r in results)
    if args.json:
        print(json.dumps({"passed": passed, "checks": [r.__dict__ for r in results]}))
    else:
        for r in results:
            print(f"{'PASS' if r.passed else 'FAIL'}  {r.name:<26} {r.detail}")
        print(f"{sum(r.passed for r in results)}/{len(results)} checks passed")
    return 0 if passed else 1
