"""The chapter-4 experiment commands (Tables 4-1, 4-2, Figs 4-3, 4-5, 4-6) on a few demonstrations."""

from __future__ import annotations

import json

import numpy as np
import pytest

from iras_drake.cli import main


@pytest.mark.parametrize("exp", ["table4-1", "table4-2"])
def test_tables_print_rms_per_method_and_arm(exp, capsys):
    assert main(["learning-study", exp, "--max-demos", "6", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    methods = ("adaptive_mean_shift", "fixed_mean_shift", "kmeans") if exp == "table4-1" else \
        ("with_pca", "without_pca")
    for m in methods:
        for arm in ("left", "right"):
            r = res[m][arm]
            assert r["n_primitives"] >= 2 and 0 < r["rotational_deg"] < 20 and 0 < r["translation_mm"] < 60
    if exp == "table4-1":  # K-means uses the adaptive method's count
        assert {a: res["kmeans"][a]["n_primitives"] for a in ("left", "right")} == \
            {a: res["adaptive_mean_shift"][a]["n_primitives"] for a in ("left", "right")}
    assert res["units"] == {"rotational": "deg", "translation": "mm"}


@pytest.mark.parametrize("exp", ["fig4-3", "fig4-5", "fig4-6"])
def test_figures_are_written_as_png(exp, tmp_path, capsys):
    out = tmp_path / f"{exp}.png"
    assert main(["learning-study", exp, "--max-demos", "4", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    assert str(out) in capsys.readouterr().out


def test_sheather_jones_pilot_over_counts_modes_normal_reference_does_not():
    """Measured pitfall (docs/architecture.md): the density-optimal plug-in is too small for
    counting modes."""
    from iras_drake.data.synthetic import cohort
    from iras_drake.learning.bandwidth import normal_reference_bandwidth, sheather_jones_bandwidth
    from iras_drake.learning.meanshift import adaptive_mean_shift
    from iras_drake.learning.pca import fit_pca
    from iras_drake.learning.pipeline import DISPLAY, SkillLearner

    trials = cohort("tissue_division")[:3]
    learner = SkillLearner().fit(trials)
    x = learner.aligned_["left"].reshape(-1, 5)
    z = fit_pca(x, 0.95, 1.0 / DISPLAY).transform(x)
    nr = adaptive_mean_shift(z, normal_reference_bandwidth(z)).n_clusters
    sj = adaptive_mean_shift(z, sheather_jones_bandwidth(z)).n_clusters
    truth = trials[0].meta.extra["n_primitives_true"]["left"]
    assert abs(nr - truth) <= 0.25 * truth + 1
    assert sj > 3 * truth
    assert np.isfinite(sj)
