"""``iras device-lcm-bridge``: a device that speaks LCM, behind the host's ZeroMQ link."""

from __future__ import annotations

import argparse
import json
import signal

from iras_drake.commands import add_link_arguments

NAME = "device-lcm-bridge"
HELP = "relay the device protocol between ZeroMQ (the host, with the key) and an LCM device"
DESCRIPTION = (
    "Binds --endpoint with the device key (--key-file or $IRAS_DEVICE_KEY) as the device would, and "
    "relays every command frame to LCM channel --command-channel and every frame of "
    "--status-channel back (payloads: the protocol's frames, docs/architecture.md 'Device "
    "interface'). --lcm-url is Drake's LCM URL (default: LCM's own, UDP multicast)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from iras_drake.device.lcm_bridge import COMMAND_CHANNEL, STATUS_CHANNEL

    add_link_arguments(p)
    p.add_argument("--lcm-url", default="", help="Drake LCM URL (default: LCM's default)")
    p.add_argument("--command-channel", default=COMMAND_CHANNEL, help="default: %(default)s")
    p.add_argument("--status-channel", default=STATUS_CHANNEL, help="default: %(default)s")


def run(args: argparse.Namespace) -> int:
    from pydrake.lcm import DrakeLcm

    from iras_drake.device.lcm_bridge import LcmBridge
    from iras_drake.device.transport import DeviceServer, load_key

    server = DeviceServer(args.endpoint, load_key(args.key_file))
    bridge = LcmBridge(server, DrakeLcm(args.lcm_url) if args.lcm_url else DrakeLcm(),
                       args.command_channel, args.status_channel)
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    print(json.dumps({"event": "listening", "endpoint": server.endpoint}), flush=True)
    try:
        while not stopping:
            bridge.step(0.001)
    finally:
        server.close()
        print(json.dumps({"event": "summary", **bridge.counts}), flush=True)
    return 0
