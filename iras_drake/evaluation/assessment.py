"""The basic assessment printed after every simulated operation (thesis 3.1), pure.

Time spent, the average tool-tip velocity and the path length per instrument (and per arm), the
number of bleeding sites and of perfusions, and the procedure's outcome (clips, division of the
duct and whether it was between clips, cautery in and outside the dissection zone).

The motion figures come from :mod:`iras_drake.evaluation.metrics`. Per instrument, a step (from one
frame to the next) counts for the instrument an arm holds at both of its frames; the step in
which a port changes tool counts for the arm but for neither instrument. An instrument's mean
tip speed is its path length over the time it was held (both arms pooled if both held it).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from iras_drake.conventions import ARMS, to_mm
from iras_drake.data.trial import TOOLS, Trial
from iras_drake.evaluation.metrics import event_counts, mean_tip_speed, path_length, task_time


def assess(trial: Trial) -> dict:
    """The assessment of one trial as a JSON-able dict (SI units; keys name their unit)."""
    tool_id = np.asarray(trial.tool_id, int)
    tools: dict[str, dict] = {}
    for k, name in enumerate(TOOLS):
        length = held = 0.0
        arms = []
        for a, arm in enumerate(ARMS):
            if not np.any(tool_id[:, a] == k):
                continue
            view = dataclasses.replace(trial, subtask=tool_id[:, a])  # "subtask" = tool held
            length += path_length(view, arm, subtask=k)
            held += task_time(view, subtask=k)
            arms.append(arm)
        if arms:
            tools[name] = {"arms": arms, "time_s": held, "path_length_m": length,
                           "mean_tip_speed_m_per_s": length / held if held > 0 else 0.0}
    arms_out = {arm: {"path_length_m": path_length(trial, arm),
                      "mean_tip_speed_m_per_s": mean_tip_speed(trial, arm)} for arm in ARMS}
    counts = event_counts(trial)
    cuts = [e for e in trial.events if e.kind == "cut"]
    first_cut = cuts[0] if cuts else None
    return {
        "time_s": task_time(trial),
        "bleeding_sites": int(counts.get("bleeding", 0)),
        "perfusions": int(counts.get("perfusion", 0)),
        "tools": tools,
        "arms": arms_out,
        "clips": int(counts.get("clip", 0)),
        "duct_divided": first_cut is not None,
        "cut_between_clips": bool(first_cut.info.get("between_clips", False)) if first_cut else None,
        "cautery_in_zone": int(counts.get("cautery", 0)),
        "cautery_outside_zone": int(counts.get("cautery_outside", 0)),
        "events": {k: int(v) for k, v in sorted(counts.items())},
    }


def format_assessment(a: dict, title: str = "") -> str:
    """The assessment as text (mm and mm/s at this edge)."""
    lines = [f"Basic assessment{': ' + title if title else ''}",
             f"  time spent         {a['time_s']:9.2f} s",
             f"  bleeding sites     {a['bleeding_sites']:9d}",
             f"  perfusions         {a['perfusions']:9d}",
             "",
             f"  {'instrument':<18} {'arm':<11} {'held (s)':>9} {'path (mm)':>10} "
             f"{'mean tip speed (mm/s)':>22}"]

    def row(name: str, arms: str, held: float, t: dict) -> str:
        path, speed = float(to_mm(t["path_length_m"])), float(to_mm(t["mean_tip_speed_m_per_s"]))
        return f"  {name:<18} {arms:<11} {held:9.2f} {path:10.1f} {speed:22.2f}"

    for name, t in a["tools"].items():
        lines.append(row(name, ",".join(t["arms"]), t["time_s"], t))
    for arm, t in a["arms"].items():
        lines.append(row(f"(whole {arm} arm)", arm, a["time_s"], t))
    cut = ("not divided" if not a["duct_divided"] else
           "divided between clips" if a["cut_between_clips"] else "divided NOT between clips")
    lines += ["",
              f"  clips deployed     {a['clips']:9d}",
              f"  cystic duct        {cut}",
              f"  cautery            {a['cautery_in_zone']} in the dissection zone, "
              f"{a['cautery_outside_zone']} outside",
              "  events             " + (", ".join(f"{k} {v}" for k, v in a["events"].items()) or "none")]
    return "\n".join(lines)
