"""Subcommands of ``iras``: each module defines NAME, HELP, add_arguments(parser), run(args)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_link_arguments(p: argparse.ArgumentParser) -> None:
    """The device link's ``--endpoint`` and ``--key-file`` (every ``iras device-*`` command)."""
    p.add_argument("--endpoint", required=True, help="tcp://127.0.0.1:PORT or ipc://PATH")
    p.add_argument("--key-file", type=Path, default=None, help="the device key (z85, chmod 600)")
