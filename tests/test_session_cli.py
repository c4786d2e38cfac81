"""``iras session``'s options on top of its config file: a zero is a value, not "not given"."""

from __future__ import annotations

import argparse

from iras_drake.commands import session as cmd


def _args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    return p.parse_args(argv)


def test_familiarisation_zero_leaves_no_familiarisation_trial(tmp_path):
    cfg = cmd.session_config(_args(["--familiarisation", "0", "--cycles", "2", "--out", str(tmp_path)]))
    assert cfg.familiarisation == 0
    assert "familiarisation" not in cfg.curriculum()
    assert cfg.curriculum().count("guided") == 2


def test_options_not_given_keep_the_config_file(tmp_path):
    conf = tmp_path / "session.yaml"
    conf.write_text("familiarisation: 3\ncycles: 1\ntests: 1\n")
    cfg = cmd.session_config(_args(["--config", str(conf), "--tests", "2"]))
    assert cfg.curriculum() == ["familiarisation"] * 3 + ["guided", "practice", "test", "test"]
    assert cfg.out == "iras_out/session"
