"""``iras friction-id`` end to end on the Drake plant (small): identification and compensation."""

from __future__ import annotations

import json

import pytest

from iras_drake.cli import main
from iras_drake.trainer.friction import PITCH_THESIS, YAW_THESIS
from iras_drake.trainer.friction_id import load_fit_params


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fid")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["friction-id", "--reps", "3", "--levels", "1", "4", "7", "--methods", "none", "dob",
                     "--out", str(out), "--json"])
    return code, json.loads(buf.getvalue().strip().splitlines()[-1]), out


def test_friction_id_recovers_the_plants_friction_and_writes_the_figures(run):
    code, doc, out = run
    assert code == 0
    for axis, truth in (("pitch", PITCH_THESIS), ("yaw", YAW_THESIS)):
        m = doc["axes"][axis]
        assert m["fit"]["r2"] >= 0.95
        assert m["fit_rms_error_vs_truth_N"] <= 0.1
        assert m["truth"]["a0"] == truth.a0  # the plant's own parameters are the reference
        assert m["dob"]["volume_reduction_pct"] >= 80.0
        assert m["dob"]["max_residual_N"] <= 0.5
        for name in (f"fig_3_11_{axis}.png", f"fig_3_12_{axis}.png", f"fig_3_13_{axis}_dob.png"):
            assert (out / name).stat().st_size > 1000
    fitted = load_fit_params(out / "friction_fit.json")
    assert set(fitted) == {"pitch", "yaw"}


def test_friction_id_refuses_bad_options(tmp_path, capsys):
    assert main(["friction-id", "--reps", "0", "--out", str(tmp_path)]) == 2
    assert "friction_id.repetitions" in capsys.readouterr().err
