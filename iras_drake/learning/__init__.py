"""Skill learning of thesis chapter 4 (Fig 4-1), pure numpy/scipy (no Drake).

Modules: :mod:`.dtw` (multi-dimensional DTW per subtask, 4.1.1), :mod:`.pca` (eq 4.2),
:mod:`.bandwidth` (plug-in pilot bandwidths), :mod:`.meanshift` (eq 4.4-4.7, adaptive and fixed),
:mod:`.gmm` (EM, eq 4.8, projection back eq 4.9), :mod:`.gmr` (eq 4.10-4.13), :mod:`.pipeline`
(``SkillLearner`` / ``SkillModel``, eq 4.14, save/load as arrays + JSON), :mod:`.trajectory`
(a model as a smooth, time-scaled joint reference), :mod:`.experiments` (Tables 4-1, 4-2,
Figs 4-3, 4-5, 4-6). The LeafSystem is :class:`iras_drake.systems.gmr_source.GmrTrajectorySource`.
"""
