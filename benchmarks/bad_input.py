"""Bad input, measured: a fuzz corpus over every loader in process, and hand-written attempts of a
careful user and of an attacker on the same machine through the ``iras`` command as subprocesses.

In process (a fixed seed): for each loader of :data:`iras_drake.loaders.LOADERS`, its valid sample
(:func:`iras_drake.loaders.write_samples`) replaced by random bytes, truncated at a random offset,
damaged at random bytes, and (JSON and YAML inputs) given random documents or random values at
random keys. Every case must end in a valid object or the error family, within 10 s.

As subprocesses: the attempts of the safety report (truncated trials for every command that reads
them, absurd scenario values, YAML 1.1 floats, duplicate keys, binary files, paths out of the
dataset in sidecars and indexes, a second recording of a subject, absurd recording flags, a
visualizer and a browser session's sockets, control messages without the key or from another
origin). Each must exit 0 or 2 with one line, never a traceback or a hang; nothing may be written
outside the dataset folder; no socket may listen beyond loopback; no control without the key may
move the robot.

The last line printed is one JSON object: ``cases``, ``named_errors``, ``valid``,
``other_exceptions``, ``hangs`` (over 10 s), ``writes_outside_root``, ``listening_non_loopback``,
``control_without_secret_moved_robot``.

Run: ``PYTHONPATH=. python benchmarks/bad_input.py [--cases-per-kind N] [--seed S]``.
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

from iras_drake.errors import IrasError
from iras_drake.loaders import LOADERS, copy_sample, json_slots, write_samples

HANG_S = 10.0  # an in-process load slower than this is a hang
#: A CLI attempt slower than this is a hang: the subprocess's time includes Python and the command's
#: imports (2-20 s on a loaded 2-core machine), not only the file it refuses.
CLI_HANG_S = 60.0
ROOT = Path(__file__).resolve().parents[1]
JSON_LOADERS = ("index", "skill_model", "recognizer", "friction_fit", "haptic_reference", "csv")
YAML_LOADERS = ("scenario", "rating", "session_config")
TARGET = {"index": "index.json", "skill_model": "model.json"}


# --- in-process corpus ------------------------------------------------------------------------------


def _target(name: str, path: Path, rng: np.random.Generator) -> Path:
    if name == "recognizer":
        return path.with_suffix(".json" if rng.random() < 0.5 else ".npz")
    if name == "jigsaws":
        files = sorted(p for p in path.rglob("*.txt"))
        return files[int(rng.integers(len(files)))]
    if name == "csv" and rng.random() < 0.3:
        return path.with_suffix(".json")
    return path / TARGET[name] if name in TARGET else path


def _random_json(rng: np.random.Generator, depth: int = 0):
    r = rng.random()
    if depth > 3 or r < 0.45:
        return [
            None,
            True,
            False,
            int(rng.integers(-(10**9), 10**9)),
            float(rng.normal() * 10.0 ** int(rng.integers(-5, 308))),
            "",
            "../../x",
            "/etc/passwd",
            "\u0000",
            "a" * int(rng.integers(0, 50)),
            -7,
            1.9,
            10**30,
            [],
            {},
        ][int(rng.integers(15))]
    if r < 0.7:
        return [_random_json(rng, depth + 1) for _ in range(int(rng.integers(0, 4)))]
    keys = [
        "schema",
        "schema_version",
        "trials",
        "file",
        "models",
        "events",
        "meta",
        "t",
        "points",
        "axes",
        "config",
        "info",
        "key",
        "arm",
        "task",
        "x",
    ]
    return {
        keys[int(rng.integers(len(keys)))]: _random_json(rng, depth + 1)
        for _ in range(int(rng.integers(0, 4)))
    }


def _replace_random_key(doc, rng: np.random.Generator):
    nodes = json_slots(doc)
    if not nodes:
        return _random_json(rng)
    parent, k = nodes[int(rng.integers(len(nodes)))]
    parent[k] = _random_json(rng)
    return doc


YAML_WORDS = [
    "plant",
    "controller",
    "trajectory",
    "logging",
    "hand",
    "supervisor",
    "sensors",
    "visualizer",
    "time_step_s",
    "rate_hz",
    "duration_s",
    "damping",
    "ki",
    "seed",
    "mode",
    "urdf",
    "name",
    "goals",
    "checklist",
    "reviewer",
    "subject",
    "trainee",
    "cycles",
    "report",
    "1",
    "autonomy",
]
YAML_VALUES = [
    "1e-3",
    "1.0e+12",
    "1.0e-12",
    ".nan",
    "-.inf",
    "yes",
    "no",
    "~",
    "!!python/object/apply:os.system [ls]",
    "&a [*a]",
    "/etc/passwd",
    "../../x",
    "-5",
    "0",
    "3",
    "1e308",
    "'text'",
    "[1, 2]",
    "{a: 1}",
    '"\\x00"',
]


def _random_yaml(rng: np.random.Generator) -> bytes:
    lines = []
    for _ in range(int(rng.integers(0, 6))):
        k = YAML_WORDS[int(rng.integers(len(YAML_WORDS)))]
        if rng.random() < 0.4:
            lines.append(f"{k}:")
            for _ in range(int(rng.integers(1, 4))):
                lines.append(
                    f"  {YAML_WORDS[int(rng.integers(len(YAML_WORDS)))]}: "
                    f"{YAML_VALUES[int(rng.integers(len(YAML_VALUES)))]}"
                )
        else:
            lines.append(f"{k}: {YAML_VALUES[int(rng.integers(len(YAML_VALUES)))]}")
    if rng.random() < 0.1 and lines:
        lines.append(lines[0])  # a duplicate key
    return "\n".join(lines).encode()


def _mutate(kind: str, target: Path, rng: np.random.Generator) -> None:
    data = target.read_bytes()
    if kind == "bytes":
        target.write_bytes(rng.integers(0, 256, int(rng.integers(0, 4096)), dtype=np.uint8).tobytes())
    elif kind == "truncate":
        target.write_bytes(data[: int(rng.integers(0, max(len(data), 1)))])
    elif kind == "damage":
        b = bytearray(data)
        for _ in range(int(rng.integers(1, 16))):
            if b:
                lim = len(b) if rng.random() < 0.3 else min(len(b), 8192)
                b[int(rng.integers(lim))] = int(rng.integers(256))
        target.write_bytes(bytes(b))
    elif kind == "json":
        try:
            doc = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError):
            doc = None
        doc = _random_json(rng) if doc is None or rng.random() < 0.25 else _replace_random_key(doc, rng)
        target.write_text(json.dumps(doc))
    elif kind == "yaml":
        target.write_bytes(_random_yaml(rng))


def run_corpus(samples: dict[str, Path], work: Path, per_kind: int, seed: int, log) -> dict:
    rng = np.random.default_rng(seed)
    counts = Counter()
    others: Counter = Counter()
    slowest = 0.0
    plan = []
    for name in sorted(LOADERS):
        kinds = (
            ["bytes", "truncate", "damage"]
            + (["json"] if name in JSON_LOADERS else [])
            + (["yaml"] if name in YAML_LOADERS else [])
        )
        plan += [(name, k) for k in kinds for _ in range(per_kind)]
    for i, (name, kind) in enumerate(plan):
        case = work / f"c{i % 4}"
        if case.exists():
            shutil.rmtree(case)
        case.mkdir(parents=True)
        path = copy_sample(samples[name], case / samples[name].name)
        target = _target(name, path, rng) if name != "jigsaws" else _target(name, path, rng)
        if name == "csv" and kind == "json":
            target = path.with_suffix(".json")
        if name in ("index", "skill_model") and kind == "json":
            target = path / TARGET[name]
        if name == "recognizer" and kind == "json":
            target = path.with_suffix(".json")
        _mutate(kind, target, rng)
        faulthandler.dump_traceback_later(600, exit=True)  # a real hang ends the run with a trace
        t0 = time.monotonic()
        try:
            LOADERS[name](path)
            outcome = "valid"
        except IrasError:
            outcome = "named_errors"
        except Exception as exc:  # noqa: BLE001 -- counted: the target is zero
            outcome = "other_exceptions"
            tb = traceback.extract_tb(exc.__traceback__)[-1]
            others[f"{name}/{kind}: {type(exc).__name__} at {Path(tb.filename).name}:{tb.lineno}"] += 1
        faulthandler.cancel_dump_traceback_later()
        dt = time.monotonic() - t0
        slowest = max(slowest, dt)
        counts[outcome] += 1
        if dt > HANG_S:
            counts["hangs"] += 1
        if (i + 1) % 500 == 0:
            log(f"  {i + 1}/{len(plan)} cases: {dict(counts)}")
    return {"counts": counts, "others": others, "slowest_s": slowest, "cases": len(plan)}


# --- hand-written attempts through the CLI -------------------------------------------------------


def _snapshot(root: Path) -> dict[Path, float]:
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = Path(dirpath) / f
            try:
                out[p] = p.stat().st_mtime_ns
            except OSError:
                pass
    return out


def _iras(args: list[str], cwd: Path, timeout: float = 300.0) -> tuple[int, str, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.monotonic()
    try:
        p = subprocess.run(
            [sys.executable, "-m", "iras_drake.cli", *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=cwd,
            env=env,
        )
        return p.returncode, p.stderr, time.monotonic() - t0
    except subprocess.TimeoutExpired:
        return -9, "timeout", time.monotonic() - t0


#: What the refusal must name, by attempt label (before any ':').
EXPECT = {
    "truncated trial": "truncated",
    "scenario controller.rate_hz 1e12": "controller.rate_hz",
    "scenario plant.time_step_s 1e-12": "plant.time_step_s",
    "scenario logging.rate_hz 1e9": "logging.rate_hz",
    "scenario trajectory.rate_hz 1e9": "trajectory.rate_hz",
    "scenario hand.damping 1e12": "hand.damping",
    "scenario controller.ki 1e300": "controller.ki",
    "scenario sensors.seed -5": "sensors.seed",
    "scenario plant.urdf /etc/passwd": "plant.urdf",
    "scenario duplicate keys": "duplicate key",
    "scenario python tag": "python/object",
    "binary scenario": "binary",
    "index entry ../..": "outside",
    "index entry absolute": "outside",
    "duplicate index entries": "duplicate",
    "record --duration nan": "--duration",
    "record --duration -1": "--duration",
    "record --duration 0": "--duration",
    "record --rate 1e7": "--rate",
    "sidecar events a string": "events",
    "skill model json list": "JSON object",
    "skill model with no models": "models",
}


def cli_attempts(samples: dict[str, Path], work: Path, log) -> dict:
    """Each attempt: (label, argv, allowed exit codes, folder it may write into)."""
    from iras_drake.data.csv_io import read_csv, write_csv

    sandbox = work / "sandbox"
    sandbox.mkdir()
    trunc = sandbox / "truncated.h5"
    data = samples["trial"].read_bytes()
    trunc.write_bytes(data[: len(data) // 2])
    tds = sandbox / "truncated_ds"
    shutil.copytree(samples["index"], tds)
    member = next(tds.rglob("*.h5"))
    member.write_bytes(member.read_bytes()[: member.stat().st_size // 2])
    attempts: list[tuple[str, list[str], set[int], Path | None]] = []
    for cmd in (
        ["assess", str(trunc)],
        ["export", str(trunc), "--format", "csv", "--out", str(sandbox / "x1")],
        ["learn", str(tds), "--out", str(sandbox / "m1")],
        ["evaluate", str(tds), "--out", str(sandbox / "e1")],
    ):
        attempts.append((f"truncated trial: {cmd[0]}", cmd, {2}, sandbox))
    scen = {
        "controller.rate_hz 1e12": "controller:\n  rate_hz: 1.0e+12\n",
        "plant.time_step_s 1e-12": "plant:\n  time_step_s: 1.0e-12\n",
        "logging.rate_hz 1e9": "logging:\n  rate_hz: 1.0e+9\n",
        "trajectory.rate_hz 1e9": "trajectory:\n  rate_hz: 1.0e+9\n",
        "hand.damping 1e12": "hand:\n  damping: 1.0e+12\n",
        "controller.ki 1e300": "controller:\n  ki: 1.0e+300\n",
        "sensors.seed -5": "sensors:\n  seed: -5\n",
        "plant.urdf /etc/passwd": "plant:\n  urdf: /etc/passwd\n",
        "duplicate keys": "plant:\n  gravity: true\nplant:\n  gravity: false\n",
        "python tag": "!!python/object/apply:os.system ['touch pwned']\n",
    }

    def scenario_attempt(label: str, data: bytes) -> None:
        folder = sandbox / f"scenario_{len(attempts)}"  # iras diagrams builds every scenario of a folder
        folder.mkdir()
        (folder / "s.yaml").write_bytes(data)
        attempts.append((label, ["diagrams", str(folder)], {2}, sandbox))

    for label, text in scen.items():
        scenario_attempt(f"scenario {label}", text.encode())
    scenario_attempt("binary scenario", b"\x89PNG\r\n\x1a\n\x00\x00\x00")
    # paths out of the dataset: a sidecar whose task climbs out, an absolute task, an index with ..
    src = sandbox / "csv_src"
    src.mkdir()
    base = read_csv(samples["csv"])
    for i, task in enumerate(["../../../../outside", str(work / "abs_outside"), "..", "a/../../b"]):
        base.meta.task, base.meta.trial_number = task, i
        write_csv(base, src / f"t{i}.csv")
    attempts.append(
        (
            "import: sidecar tasks leaving --out",
            ["import", str(src), "--format", "csv", "--out", str(sandbox / "imported")],
            {0},
            sandbox / "imported",
        )
    )
    for label, rel in (("index entry ../..", "../../outside.h5"), ("index entry absolute", "/etc/passwd")):
        ds = sandbox / f"ds_{len(attempts)}"
        shutil.copytree(samples["index"], ds)
        d = json.loads((ds / "index.json").read_text())
        d["trials"][0]["file"] = rel
        (ds / "index.json").write_text(json.dumps(d))
        for cmd in (
            ["learn", str(ds), "--out", str(sandbox / "m2")],
            ["export", str(ds), "--format", "csv", "--out", str(sandbox / "x2")],
            ["dataset", "verify", str(ds)],
        ):
            attempts.append((f"{label}: {cmd[0]}", cmd, {2}, sandbox))
    dup = sandbox / "dup_ds"
    shutil.copytree(samples["index"], dup)
    d = json.loads((dup / "index.json").read_text())
    d["trials"].append(dict(d["trials"][0]))
    (dup / "index.json").write_text(json.dumps(d))
    attempts.append(
        ("duplicate index entries: learn", ["learn", str(dup), "--out", str(sandbox / "m3")], {2}, sandbox)
    )
    attempts.append(("duplicate index entries: verify", ["dataset", "verify", str(dup)], {3}, dup))
    attempts.append(("reindex", ["dataset", "reindex", str(dup)], {0}, dup))
    rec = sandbox / "rec"
    for k in range(2):
        attempts.append(
            (
                f"record the same subject again ({k})",
                ["record", "--out", str(rec), "--via", "fast", "--duration", "0.2", "--subject", "S1"],
                {0},
                rec,
            )
        )
    for flag, value in (("--duration", "nan"), ("--duration", "-1"), ("--duration", "0"), ("--rate", "1e7")):
        attempts.append((f"record {flag} {value}", ["record", "--out", str(rec), flag, value], {2}, rec))
    # damaged sidecar / index / model contents through commands
    bad_side = sandbox / "bad_side"
    bad_side.mkdir()
    write_csv(read_csv(samples["csv"]), bad_side / "t.csv")
    side = json.loads((bad_side / "t.json").read_text())
    (bad_side / "t.json").write_text(json.dumps({**side, "events": "x"}))
    attempts.append(
        (
            "sidecar events a string",
            ["import", str(bad_side), "--format", "csv", "--out", str(sandbox / "i2")],
            {2},
            sandbox,
        )
    )
    model = sandbox / "model_list"
    shutil.copytree(samples["skill_model"], model)
    (model / "model.json").write_text("[]")
    scenario_attempt(
        "skill model json list", f"trajectory:\n  source: skill_model\n  path: {model}\n".encode()
    )
    empty = sandbox / "model_empty"
    shutil.copytree(samples["skill_model"], empty)
    doc = json.loads((empty / "model.json").read_text())
    (empty / "model.json").write_text(json.dumps({**doc, "models": []}))
    scenario_attempt(
        "skill model with no models", f"trajectory:\n  source: skill_model\n  path: {empty}\n".encode()
    )

    counts = Counter()
    failures = []
    outside = 0
    slowest = 0.0
    for label, argv, ok_codes, allowed in attempts:
        before = _snapshot(work)
        rc, err, dt = _iras(argv, sandbox)
        after = _snapshot(work)
        changed = [p for p, m in after.items() if before.get(p) != m]
        escaped = [p for p in changed if not p.resolve().is_relative_to(allowed.resolve())]
        outside += len(escaped)
        # the refusal is one line "iras CMD: error: ..." (progress lines before it are fine), no traceback
        lines = err.strip().splitlines()
        one_line = rc != 2 or ("Traceback" not in err and bool(lines) and lines[-1].startswith("iras ")
                               and sum(": error: " in ln for ln in lines) == 1)
        want = EXPECT.get(label.split(":")[0])
        one_line = one_line and (rc != 2 or want is None or want in err)  # refused for the right reason
        slowest = max(slowest, dt)
        if rc == -9 or dt > CLI_HANG_S:
            counts["hangs"] += 1
        if rc in ok_codes and one_line:
            counts["valid" if rc in (0, 3) else "named_errors"] += 1
        else:
            counts["other_exceptions"] += 1
            failures.append(f"{label}: exit {rc}: {err.strip().splitlines()[-1] if err.strip() else ''}")
        msg = err.strip().splitlines()[-1][:160] if err.strip() else ""
        log(f"  cli {label}: exit {rc} in {dt:.1f} s: {msg}")
    if (sandbox / "pwned").exists() or (work / "abs_outside").exists():
        outside += 1
    log(f"  slowest CLI attempt {slowest:.1f} s (process start, imports included)")
    return {"counts": counts, "failures": failures, "outside": outside, "cases": len(attempts)}


# --- network ---------------------------------------------------------------------------------------


def network_checks(work: Path, log) -> dict:
    """Sockets of a browser session (Meshcat + control server) and of the project's Meshcat in this
    process; control messages without the key, with a wrong one, and from another origin."""
    import ipaddress

    import psutil
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    from iras_drake.diagram.visualizer import local_meshcat
    from iras_drake.operator.browser_teleop import BUTTON_START, joint_slider_name, teleop_channel
    from iras_drake.web.control import ControlServer

    def beyond(proc) -> list:
        out = []
        for c in proc.net_connections(kind="inet"):
            if (
                c.status == psutil.CONN_LISTEN
                and not ipaddress.ip_address(c.laddr.ip.split("%")[0]).is_loopback
            ):
                out.append(c.laddr)
        return out

    listening = 0
    mc = local_meshcat(port=0)
    channel = teleop_channel()
    pitch = joint_slider_name(0)
    moved = False
    with ControlServer(channel, port=0) as srv:
        listening += len(beyond(psutil.Process()))
        url = f"ws://127.0.0.1:{srv.port}/ws"
        try:
            connect(url, origin="http://evil.example").close()
            moved = True  # a foreign origin was even accepted
        except InvalidStatus:
            pass
        for key in ("", "guess", srv.secret.token[:-1]):
            with connect(url) as ws:
                ws.send(json.dumps({"type": "hello", "key": key}))
                ws.recv(timeout=10)
                ws.send(json.dumps({"type": "set", "name": pitch, "value": 25}))
                ws.send(json.dumps({"type": "press", "name": BUTTON_START}))
                time.sleep(0.3)
        moved = moved or channel.value(pitch) != 0.0 or channel.clicks(BUTTON_START) != 0
    del mc
    # a real browser session as a subprocess: its sockets while it runs
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "iras_drake.cli",
            "record",
            "--operator",
            "browser",
            "--out",
            str(work / "browser_ds"),
            "--port",
            "0",
            "--session-seconds",
            "3",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen = set()
    try:
        ps = psutil.Process(proc.pid)
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                socks = [c for c in ps.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
                seen.update((c.laddr.ip, c.laddr.port) for c in socks)
                listening = max(listening, len(beyond(ps)))
            except psutil.NoSuchProcess:
                break
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate(timeout=60)
    log(f"  browser session listened on {sorted(seen)} (exit {proc.returncode})")
    leaked = err.count("key=")
    return {"listening": listening, "moved": moved, "secret_prints": leaked, "browser_sockets": len(seen)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases-per-kind", type=int, default=120, help="in-process cases per loader and kind")
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--skip-cli", action="store_true", help="only the in-process corpus")
    args = ap.parse_args()

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="iras_bad_input_") as tmp:
        work = Path(tmp)
        samples = write_samples(work / "samples")
        log(
            f"in-process corpus ({args.cases_per_kind} per loader and kind, seed {args.seed}); "
            f"load {os.getloadavg()[0]:.1f}"
        )
        corpus = run_corpus(samples, work / "corpus", args.cases_per_kind, args.seed, log)
        for k, v in corpus["others"].most_common(30):
            log(f"  other exception x{v}: {k}")
        cli = {"counts": Counter(), "failures": [], "outside": 0, "cases": 0}
        net = {"listening": 0, "moved": False}
        if not args.skip_cli:
            log("hand-written attempts through the CLI")
            cli = cli_attempts(samples, work, log)
            for f in cli["failures"]:
                log(f"  FAILED {f}")
            log("network")
            net = network_checks(work, log)
    c = corpus["counts"] + cli["counts"]
    log(
        f"{corpus['cases']} in-process cases (slowest {corpus['slowest_s']:.2f} s), {cli['cases']} CLI "
        f"attempts, {time.monotonic() - t0:.0f} s in all; load average {os.getloadavg()}"
    )
    print(
        json.dumps(
            {
                "cases": corpus["cases"] + cli["cases"],
                "named_errors": c["named_errors"],
                "valid": c["valid"],
                "other_exceptions": c["other_exceptions"],
                "hangs": c["hangs"],
                "writes_outside_root": cli["outside"],
                "listening_non_loopback": net["listening"],
                "control_without_secret_moved_robot": bool(net["moved"]),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
