"""Synthetic cohorts written in the layout of real recordings (JIGSAWS text files).

* :mod:`~iras_drake.data.cohorts.skill_decoupled` -- subjects whose personal style (speed, pauses,
  path shape, port-placement roll) is independent of their skill, so that duration alone ranks
  them wrongly (``iras synth --cohort skill_decoupled``).
"""
