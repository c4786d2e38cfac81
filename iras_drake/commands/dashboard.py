"""``iras dashboard``: the instructor dashboard in the browser (iras_drake.web.dashboard)."""

from __future__ import annotations

import argparse
import sys
import time

NAME = "dashboard"
HELP = "the instructor dashboard: trainees, learning curves with the expert band, cohorts (browser)"
DESCRIPTION = """\
Serves the records (--db URL, else $IRAS_DB, else iras_out/records.sqlite) on
http://127.0.0.1:PORT: the trainees with their proficiency, one trainee's learning curves per
metric with the expert band and their sessions with links to reports and replays, the groups
compared per test. The URL printed once carries this run's key: only with it can records be
erased. Plots are drawn by plotly.js served from the installed plotly package (no network)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--db", help="records database URL (default: $IRAS_DB or iras_out/records.sqlite)")
    p.add_argument(
        "--host", help="address to listen on (default: 127.0.0.1; others are reachable from outside)"
    )
    p.add_argument("--port", type=int, default=8050, help="port (default: %(default)s; 0: any free port)")
    p.add_argument("--rules", help="proficiency rules YAML (the criterion drawn on the curves)")
    p.add_argument(
        "--for-seconds",
        type=float,
        default=None,
        help="stop after this many seconds (default: serve until Ctrl-C)",
    )


def run(args: argparse.Namespace) -> int:
    from iras_drake.config import check
    from iras_drake.records import load_rules, open_store
    from iras_drake.web.dashboard import DashboardServer
    from iras_drake.web.security import bind_host

    check(0 <= args.port <= 65535, "--port", args.port, "must be in [0, 65535]")
    rules = load_rules(args.rules)
    store = open_store(args.db)
    host = bind_host(args.host, what="the dashboard")
    try:
        srv = DashboardServer(store, host, args.port, rules)
    except OSError as exc:
        from iras_drake.errors import ConfigError

        raise ConfigError(f"cannot listen there ({exc.strerror})", field="--port", value=args.port) from None
    with srv:
        print(f"dashboard of {store.redacted}: {srv.secret.url(srv.url + '/')}", flush=True)
        try:
            t0 = time.monotonic()
            while args.for_seconds is None or time.monotonic() - t0 < args.for_seconds:
                time.sleep(0.2)
        except KeyboardInterrupt:
            print("", file=sys.stderr)
    store.close()
    return 0
