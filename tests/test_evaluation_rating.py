"""Rating sheets (GOALS, checklist): file format, bad input, aggregation (Tables 6-5/6-6), ``iras rate``."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from iras_drake.cli import main
from iras_drake.evaluation.rating import (
    CHECKLIST_ITEMS,
    GOALS_ITEMS,
    RatingSheet,
    aggregate,
    load_sheet,
    save_sheet,
    simulated_sheets,
    template_yaml,
)


def sheet_dict(reviewer="R1", subject="T01", goals=(3, 3, 3, 3, 3), checklist=(1,) * 10, group=None):
    d = {
        "schema": "iras-rating/1",
        "reviewer": reviewer,
        "subject": subject,
        "goals": dict(zip(GOALS_ITEMS, goals, strict=True)),
        "checklist": {i + 1: v for i, v in enumerate(checklist)},
    }
    if group:
        d["group"] = group
    return d


def write(tmp_path, name, d):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d))
    return p


def test_template_lists_every_item_and_a_filled_template_loads(tmp_path):
    text = template_yaml("R1", "T07", trial=3)
    for title, _ in GOALS_ITEMS.values():
        assert title in text
    for item in CHECKLIST_ITEMS:
        assert item in text
    # a blank template is refused, naming the first missing item
    p = tmp_path / "blank.yaml"
    p.write_text(text)
    with pytest.raises(ValueError, match="goals.depth_perception: missing"):
        load_sheet(p)
    filled = text
    for k in GOALS_ITEMS:
        filled = filled.replace(f"  {k}:", f"  {k}: 4", 1)
    for i in range(1, 11):
        filled = filled.replace(f"\n  {i}:", f"\n  {i}: {i % 2}", 1)
    p.write_text(filled)
    s = load_sheet(p)
    assert s.reviewer == "R1" and s.subject == "T07" and s.trial == 3
    assert s.goals_total == 20 and s.checklist_total == 5


def test_round_trip(tmp_path):
    s = RatingSheet(
        "R2",
        "T02",
        dict(zip(GOALS_ITEMS, (1, 2, 3, 4, 5), strict=True)),
        {i: i % 2 for i in range(1, 11)},
        group="A",
    )
    t = load_sheet(save_sheet(s, tmp_path / "s.yaml"))
    assert t.goals == s.goals and t.checklist == s.checklist and t.group == "A"


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["goals"].__setitem__("efficiency", 6), "goals.efficiency = 6: must be an integer 1-5"),
        (lambda d: d["goals"].__setitem__("autonomy", 0), "goals.autonomy = 0"),
        (lambda d: d["goals"].pop("tissue_handling"), "goals.tissue_handling: missing"),
        (lambda d: d["goals"].__setitem__("speed", 3), "goals.speed: unknown GOALS item"),
        (lambda d: d["checklist"].pop(7), "checklist.7: missing"),
        (lambda d: d["checklist"].__setitem__(3, 2), "checklist.3 = 2: must be 0"),
        (lambda d: d["checklist"].__setitem__(11, 1), "checklist.11: unknown item"),
        (lambda d: d.__setitem__("score", 1), "score: unknown key"),
        (lambda d: d.__setitem__("schema", "x"), "schema = 'x'"),
    ],
)
def test_bad_sheets_are_named(tmp_path, mutate, message):
    d = sheet_dict()
    mutate(d)
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        load_sheet(write(tmp_path, "bad.yaml", d))


def test_aggregation_per_reviewer_and_group_hand_computed():
    def mk(r, s, g, c, grp):
        return RatingSheet(r, s, dict(zip(GOALS_ITEMS, g, strict=True)), {i + 1: v for i, v in enumerate(c)},
                           group=grp)
    sheets = [
        mk("R1", "T1", (2, 2, 2, 2, 2), (1,) * 5 + (0,) * 5, "control"),
        mk("R1", "T2", (4, 4, 4, 4, 4), (1,) * 10, "control"),
        mk("R1", "T3", (5, 5, 5, 5, 5), (1,) * 10, "iras"),
        mk("R2", "T1", (3, 3, 3, 3, 3), (0,) * 10, "control"),
        mk("R2", "T2", (3, 3, 3, 3, 3), (1,) * 10, "control"),
        mk("R2", "T3", (4, 4, 4, 4, 4), (1,) * 10, "iras"),
    ]
    agg = aggregate(sheets)
    assert agg["reviewers"] == ["R1", "R2"] and agg["groups"] == ["control", "iras"]
    dp = agg["goals"]["depth_perception"]
    assert dp["R1"]["control"][:2] == pytest.approx((3.0, np.std([2, 4], ddof=1)))
    assert dp["R2"]["control"][:2] == pytest.approx((3.0, 0.0))
    assert dp["average"]["control"][:2] == pytest.approx((3.0, np.std([2, 4, 3, 3], ddof=1)))
    assert dp["average"]["iras"][:3] == pytest.approx((4.5, np.std([5, 4], ddof=1), 2))
    assert agg["goals"]["total"]["R1"]["control"][0] == pytest.approx(15.0)
    assert agg["checklist"]["1"]["average"]["control"][0] == pytest.approx(0.75)
    assert agg["checklist"]["total"]["R1"]["control"][0] == pytest.approx(7.5)
    # a groups file overrides the sheets' groups; a sheet with no group at all is an error
    agg2 = aggregate(sheets, {"T1": "iras", "T2": "iras", "T3": "iras"})
    assert agg2["groups"] == ["iras"]
    nogroup = RatingSheet("R1", "T9", sheets[0].goals, sheets[0].checklist)
    with pytest.raises(ValueError, match="subject 'T9': no group"):
        aggregate([nogroup])


def test_simulated_reviewers_rate_higher_skill_higher():
    sheets = simulated_sheets({"lo": 0.1, "hi": 0.9}, {"lo": "B", "hi": "A"}, {"R1": 0.0, "R2": 0.3}, rng=0)
    agg = aggregate(sheets)
    assert agg["goals"]["total"]["average"]["A"][0] > agg["goals"]["total"]["average"]["B"][0]


def test_iras_rate_cli(tmp_path, capsys):
    assert (
        main(["rate", "template", "--reviewer", "R1", "--subject", "T1", "--out", str(tmp_path / "t.yaml")])
        == 0
    )
    assert (tmp_path / "t.yaml").exists()
    p1 = write(tmp_path, "a.yaml", sheet_dict("R1", "T1", (2, 3, 2, 3, 2)))
    p2 = write(tmp_path, "b.yaml", sheet_dict("R1", "T2", (4, 4, 5, 4, 4), (0,) * 10))
    groups = tmp_path / "groups.yaml"
    groups.write_text("T1: control\nT2: iras\n")
    capsys.readouterr()
    assert main(["rate", "check", str(p1), str(p2)]) == 0
    assert "ok" in capsys.readouterr().out
    assert main(["rate", "aggregate", str(p1), str(p2), "--groups", str(groups), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["goals"]["total"]["R1"]["iras"]["mean"] == 21
    assert main(["rate", "aggregate", str(p1), str(p2), "--groups", str(groups)]) == 0
    assert "Table 6-5" in capsys.readouterr().out
    bad = write(tmp_path, "c.yaml", sheet_dict(goals=(3, 3, 9, 3, 3)))
    assert main(["rate", "check", str(bad)]) == 2
    assert "goals.efficiency = 9" in capsys.readouterr().err
