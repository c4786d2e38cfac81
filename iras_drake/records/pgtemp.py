"""A throwaway PostgreSQL server for the tests and the benchmark (not used by the product).

``TemporaryPostgres()`` runs Debian's ``initdb`` and ``pg_ctl`` (``/usr/lib/postgresql/*/bin``)
on a data folder in a temporary directory, listening on a Unix socket in that directory only
(no TCP port); a detached watchdog stops it if the process that started it ends without
:meth:`stop`. ``initdb`` refuses to run as root, so as root the server runs as the unprivileged
``postgres`` system user (or ``nobody``) via ``runuser``, and the temporary directory is given to
that user. ``url`` is the SQLAlchemy URL (psycopg 3); :meth:`stop` ends the server and removes
the folder.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def pg_bindir() -> Path | None:
    """The folder with ``initdb`` and ``pg_ctl`` (newest Debian PostgreSQL), or None."""
    for d in sorted(
        glob.glob("/usr/lib/postgresql/*/bin"), key=lambda p: int(Path(p).parent.name), reverse=True
    ):
        if Path(d, "initdb").is_file() and Path(d, "pg_ctl").is_file():
            return Path(d)
    found = shutil.which("initdb")
    return Path(found).parent if found else None


class TemporaryPostgres:
    """A PostgreSQL server in a temporary folder; see the module docstring."""

    def __init__(self, dbname: str = "iras") -> None:
        bindir = pg_bindir()
        if bindir is None:
            raise RuntimeError(
                "PostgreSQL server binaries (initdb, pg_ctl) not found: install Debian's postgresql package"
            )
        self.bindir = bindir
        self.dir = Path(tempfile.mkdtemp(prefix="iras_pg_"))
        self.data = self.dir / "data"
        self.sock = self.dir
        self.prefix: list[str] = []
        self.user = pwd.getpwuid(os.getuid()).pw_name
        if os.geteuid() == 0:
            self.user = next(u for u in ("postgres", "nobody") if _user_exists(u))
            pw = pwd.getpwnam(self.user)
            os.chown(self.dir, pw.pw_uid, pw.pw_gid)
            self.prefix = ["runuser", "-u", self.user, "--"]
        os.chmod(self.dir, 0o700)
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "LC_ALL": "C", "LANG": "C"}
        self._run(
            [
                str(bindir / "initdb"),
                "-D",
                str(self.data),
                "-A",
                "trust",
                "-U",
                "iras",
                "-E",
                "UTF8",
                "--no-sync",
            ],
            env,
        )
        opts = (
            f"-c listen_addresses='' -c unix_socket_directories='{self.sock}' -c fsync=on "
            "-c max_connections=60 -c shared_buffers=32MB"
        )
        self._run(
            [
                str(bindir / "pg_ctl"),
                "-D",
                str(self.data),
                "-o",
                opts,
                "-l",
                str(self.dir / "log"),
                "-w",
                "-t",
                "60",
                "start",
            ],
            env,
        )
        self.running = True
        self._watchdog(env)
        self._run([str(bindir / "createdb"), "-h", str(self.sock), "-U", "iras", dbname], env)
        self.url = f"postgresql+psycopg://iras@/{dbname}?host={self.sock}"

    def _watchdog(self, env: dict) -> None:
        """A detached process that stops the server and removes its folder once this process is
        gone (a test worker ended by a timeout skips its fixtures' teardown)."""
        stop = self.prefix + [
            str(self.bindir / "pg_ctl"),
            "-D",
            str(self.data),
            "-m",
            "immediate",
            "-w",
            "stop",
        ]
        script = (
            "import os, shutil, subprocess, sys, time\n"
            "owner = int(sys.argv[1])\n"
            "while True:\n"
            "    try:\n"
            "        os.kill(owner, 0)\n"
            "    except ProcessLookupError:\n"
            "        break\n"
            "    if not os.path.isdir(sys.argv[2]):\n"
            "        sys.exit(0)\n"
            "    time.sleep(1.0)\n"
            "env = {'PATH': os.environ.get('PATH', '/usr/bin:/bin')}\n"
            "subprocess.run(sys.argv[3:], env=env, capture_output=True)\n"
            "shutil.rmtree(os.path.dirname(sys.argv[2]), ignore_errors=True)\n"
        )
        subprocess.Popen(
            [sys.executable, "-c", script, str(os.getpid()), str(self.data), *stop],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )

    def _run(self, cmd: list[str], env: dict) -> None:
        r = subprocess.run(
            self.prefix + cmd, env=env, cwd=self.dir, capture_output=True, text=True, timeout=120
        )
        if r.returncode != 0:
            log = (self.dir / "log").read_text() if (self.dir / "log").is_file() else ""
            raise RuntimeError(
                f"{' '.join(cmd[:2])} failed ({r.returncode}): {r.stderr[-1500:]} {log[-1500:]}"
            )

    def stop(self) -> None:
        """Stop the server (immediate shutdown: a throwaway database) and remove its folder."""
        if getattr(self, "running", False):
            env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}
            subprocess.run(
                self.prefix
                + [str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", "immediate", "-w", "stop"],
                env=env,
                capture_output=True,
                timeout=60,
            )
            self.running = False
            time.sleep(0.1)
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self) -> TemporaryPostgres:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _user_exists(name: str) -> bool:
    try:
        pwd.getpwnam(name)
        return True
    except KeyError:
        return False


def create_database(server: TemporaryPostgres, name: str) -> str:
    """A new empty database on ``server``; returns its SQLAlchemy URL."""
    import psycopg

    with psycopg.connect(host=str(server.sock), user="iras", dbname="iras", autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return f"postgresql+psycopg://iras@/{name}?host={server.sock}"
