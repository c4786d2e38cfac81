"""Scenarios: YAML 1.2, duplicate keys, binary files, physical ranges and the resource estimate."""

from __future__ import annotations

import pytest

from iras_drake.budget import check_budget, estimate
from iras_drake.errors import ConfigError
from iras_drake.scenario import Scenario, load_scenario


def _write(tmp_path, text: str | bytes, name: str = "s.yaml"):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def test_yaml_1_2_floats(tmp_path):
    assert load_scenario(_write(tmp_path, "plant:\n  time_step_s: 1e-3\n")).plant.time_step_s == 1e-3


def test_duplicate_keys_refused_with_the_line(tmp_path):
    with pytest.raises(ConfigError, match=r"s.yaml: .*line 3.*duplicate key"):
        load_scenario(_write(tmp_path, "plant:\n  gravity: true\nplant:\n  gravity: false\n"))


@pytest.mark.parametrize("data, why", [(b"\x89PNG\r\n\x1a\n\x00\x00", "binary"),
                                       (b"name: caf\xe9\n", "not UTF-8")])
def test_binary_and_non_utf8_files_are_named(tmp_path, data, why):
    with pytest.raises(ConfigError, match=f"s.yaml: {why}"):
        load_scenario(_write(tmp_path, data))


def test_python_tags_never_run(tmp_path):
    marker = tmp_path / "ran"
    text = f'!!python/object/apply:os.system ["touch {marker}"]\n'
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(_write(tmp_path, text))
    assert not marker.exists()


@pytest.mark.parametrize("text, field, estimate_word", [
    ("controller:\n  rate_hz: 1.0e+12\n", "controller.rate_hz", "updates"),
    ("plant:\n  time_step_s: 1.0e-12\n", "plant.time_step_s", "updates"),
    ("logging:\n  rate_hz: 1.0e+9\n", "logging.rate_hz", "TB of memory"),
    ("mode:\n  kind: complete_guidance\n  trajectory:\n    rate_hz: 1.0e+9\n", "trajectory.rate_hz",
     "TB of memory"),
    ("hand:\n  damping: 1.0e+12\n", "hand.damping", "N*s/m"),
    ("controller:\n  ki: 1.0e+300\n", "controller.ki", "1/s"),
    ("sensors:\n  seed: -5\n", "sensors.seed", "integer"),
])
def test_absurd_values_are_refused_with_their_estimate(tmp_path, text, field, estimate_word):
    with pytest.raises(ConfigError) as exc:
        load_scenario(_write(tmp_path, text))
    msg = str(exc.value)
    assert field in msg and estimate_word in msg, msg


def test_budget_catches_combinations_inside_every_range():
    sc = Scenario()
    sc.trajectory.duration_s = 80000.0
    sc.logging.rate_hz = 1e5
    with pytest.raises(ConfigError, match=r"logging.rate_hz = 100000.0: a 80000 s run would need .* TB"):
        check_budget(sc)
    est = estimate(Scenario())
    assert est.total_bytes < 1e8 and est.total_steps < 1e6  # the default scenario is cheap


def test_a_non_urdf_plant_file_is_a_config_error(tmp_path):
    from iras_drake.diagram import build_diagram

    bad = _write(tmp_path, "not xml", "x.urdf")
    with pytest.raises(ConfigError, match="plant.urdf"):
        build_diagram(load_scenario(_write(tmp_path, "plant:\n  urdf: /etc/passwd\n")))
    with pytest.raises(ConfigError, match="cannot be parsed"):
        build_diagram(load_scenario(_write(tmp_path, f"plant:\n  urdf: {bad}\n")))
