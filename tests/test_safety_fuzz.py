"""Fuzz every loader (Hypothesis): random bytes, truncations, damaged bytes, random JSON for
sidecars, indexes and models, random YAML for scenarios. Each case ends in a valid object or the
error family, within a bounded time, never another exception and never a hang. The big corpus
(a fixed seed, thousands of cases) is ``benchmarks/bad_input.py``; these stay small."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from iras_drake.errors import IrasError
from iras_drake.loaders import LOADERS, copy_sample, json_slots, write_samples

pytestmark = pytest.mark.timeout(600)
BOUND_S = 10.0  # a case taking longer counts as a hang
FUZZ = settings(max_examples=12, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

# the file each loader reads inside its sample (a folder loader: the file the fuzz replaces)
TARGET = {"index": "index.json", "skill_model": "model.json", "recognizer": None,
          "jigsaws": "meta_file_Fuzz.txt"}


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    return write_samples(tmp_path_factory.mktemp("samples"))


def _target(name: str, path: Path) -> Path:
    if name == "recognizer":
        return path.with_suffix(".json")
    if name == "jigsaws":
        return next(path.glob("kinematics/AllGestures/*.txt"))
    return path / TARGET[name] if name in TARGET else path


def run_case(name: str, sample: Path, work: Path, data: bytes | None = None, edit=None) -> str:
    """Copy the sample, replace (``data``) or ``edit`` its target file, load; ``ok`` or ``named``."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    path = copy_sample(sample, work / sample.name)
    target = _target(name, path)
    if data is not None:
        target.write_bytes(data)
    if edit is not None:
        edit(target)
    t0 = time.monotonic()
    try:
        LOADERS[name](path)
        outcome = "ok"
    except IrasError as exc:
        assert str(exc), "an error of the family with no message"
        outcome = "named"
    elapsed = time.monotonic() - t0
    assert elapsed < BOUND_S, f"{name}: {elapsed:.1f} s (a hang)"
    return outcome


@pytest.mark.parametrize("name", sorted(LOADERS))
@FUZZ
@given(data=st.binary(max_size=4096))
def test_random_bytes(samples, tmp_path, name, data):
    run_case(name, samples[name], tmp_path / "w", data=data)


@pytest.mark.parametrize("name", sorted(LOADERS))
@FUZZ
@given(frac=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)),
                                                   max_size=8))
def test_truncated_and_damaged(samples, tmp_path, name, frac, flips):
    def edit(target: Path):
        b = bytearray(target.read_bytes())
        for where, value in flips:
            if b:
                b[int(where * (len(b) - 1))] = value
        target.write_bytes(bytes(b[: int(frac * len(b))]))

    run_case(name, samples[name], tmp_path / "w", edit=edit)


JSON = st.recursive(st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats(allow_nan=False)
                    | st.text(max_size=20), lambda c: st.lists(c, max_size=4)
                    | st.dictionaries(st.text(max_size=12), c, max_size=4), max_leaves=20)


@pytest.mark.parametrize("name", ["index", "skill_model", "recognizer", "friction_fit", "haptic_reference",
                                  "csv"])
@FUZZ
@given(value=JSON, key=st.integers(0, 50))
def test_random_json(samples, tmp_path, name, value, key):
    """The whole document replaced, or one of its keys (at any depth) given a random value."""
    def edit(target: Path):
        if name == "csv":
            target = target.with_suffix(".json")  # the sidecar
        doc = json.loads(target.read_text())
        nodes = json_slots(doc)
        if key == 0 or not nodes:
            doc = value
        else:
            parent, k = nodes[key % len(nodes)]
            parent[k] = value
        target.write_text(json.dumps(doc))

    run_case(name, samples[name], tmp_path / "w", edit=edit)


SCENARIO_KEYS = ["plant", "controller", "trajectory", "logging", "hand", "supervisor", "sensors",
                 "visualizer", "time_step_s", "rate_hz", "duration_s", "damping", "ki", "seed", "mode",
                 "urdf", "name"]
YAML_VALUE = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True),
                       st.text(max_size=10), st.sampled_from(["1e-3", "1.0e+12", ".nan", "-.inf", "yes",
                                                              "!!python/object:os.system", "&a [*a]",
                                                              "/etc/passwd", "../../x"]))


@FUZZ
@given(tree=st.dictionaries(st.sampled_from(SCENARIO_KEYS), st.one_of(
    YAML_VALUE, st.dictionaries(st.sampled_from(SCENARIO_KEYS), YAML_VALUE, max_size=4)), max_size=5))
def test_random_yaml_scenarios(samples, tmp_path, tree):
    def fmt(v):
        return "null" if v is None else (str(v).lower() if isinstance(v, bool) else str(v))

    lines = []
    for k, v in tree.items():
        if isinstance(v, dict):
            lines.append(f"{k}:")
            lines += [f"  {kk}: {fmt(vv)}" for kk, vv in v.items()]
        else:
            lines.append(f"{k}: {fmt(v)}")
    run_case("scenario", samples["scenario"], tmp_path / "w", data="\n".join(lines).encode())


def test_hand_written_damage_is_named(samples, tmp_path):
    """The cases of the report that gave tracebacks."""
    cases = [
        ("csv", lambda p: p.with_suffix(".json").write_text('{"schema_version": 1, "events": "x"}')),
        ("csv", lambda p: p.with_suffix(".json").write_text("[1, 2]")),
        ("csv", lambda p: p.write_text(p.read_text().replace(",", ";"))),
        ("index", lambda p: p.write_text('{"schema_version": 1, "trials": ["x"]}')),
        ("index", lambda p: p.write_text(json.dumps({"schema_version": 1, "trials": [
            {**json.loads(p.read_text())["trials"][0], "file": None}]}))),
        ("skill_model", lambda p: p.write_text("[]")),
        ("skill_model", lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "models": []}))),
    ]
    for i, (name, edit) in enumerate(cases):
        assert run_case(name, samples[name], tmp_path / f"w{i}", edit=edit) == "named", (i, name)


def test_a_recogniser_with_nan_or_a_singular_covariance_is_refused(samples, tmp_path):
    import numpy as np

    def poison(kind):
        def edit(target: Path):
            npz = target.with_suffix(".npz")
            with np.load(npz) as z:
                arr = {k: z[k] for k in z.files}
            key = next(k for k in arr if k.endswith("covars"))
            if kind == "nan":
                arr[key] = arr[key] * np.nan
            else:
                arr[key] = np.zeros_like(arr[key])
            np.savez(npz, **arr)
        return edit

    for kind, why in (("nan", "non-finite"), ("singular", "positive definite")):
        with pytest.raises(IrasError, match=why):
            path = copy_sample(samples["recognizer"], tmp_path / kind)
            poison(kind)(path.with_suffix(".json"))
            LOADERS["recognizer"](path)
