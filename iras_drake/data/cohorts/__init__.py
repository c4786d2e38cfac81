"""Synthetic cohorts written in the layout of real recordings (JIGSAWS text files), not as datasets.

* :mod:`~iras_drake.data.cohorts.layout` -- the reusable JIGSAWS-layout writer
  (:func:`~iras_drake.data.cohorts.layout.write_jigsaws_layout`) and rotation helpers.
* :mod:`~iras_drake.data.cohorts.jigsaws_like` -- ``jigsaws_like``: da Vinci-like Suturing
  recordings with the properties real ones have (``iras synth --cohort jigsaws_like``).
* :mod:`~iras_drake.data.cohorts.skill_decoupled` -- subjects whose personal style (speed, pauses,
  path shape, port-placement roll) is independent of their skill, so that duration alone ranks
  them wrongly (``iras synth --cohort skill_decoupled``).

:data:`LAYOUT_COHORTS` maps a cohort name to ``write(out_dir, scale=1.0, seed=0) -> dict`` (the
summary of what was written) and :data:`LAYOUT_VERSIONS` to its frozen generator version.
"""

from __future__ import annotations

from collections.abc import Callable

from iras_drake.data.cohorts import jigsaws_like, skill_decoupled

LAYOUT_COHORTS: dict[str, Callable[..., dict]] = {"jigsaws_like": jigsaws_like.write,
                                                  "skill_decoupled": skill_decoupled.write_layout}
LAYOUT_VERSIONS: dict[str, str] = {"jigsaws_like": jigsaws_like.VERSION,
                                   "skill_decoupled": skill_decoupled.VERSION}
