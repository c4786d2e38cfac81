"""Skill evaluation (thesis chapter 6): how good is a trainee, and does training work?

* :mod:`~iras_drake.evaluation.features` -- observation features O_st of eq 6.1.
* :mod:`~iras_drake.evaluation.expert_model` -- one Gaussian HMM per subtask, gesture or whole trial
  trained on experts; scores raw, per frame and Megali-normalised (eq 2.24-2.26); Table 6-1 ranking.
* :mod:`~iras_drake.evaluation.louo` -- expert models with users left out, checked on membership.
* :mod:`~iras_drake.evaluation.groups` -- declared levels, explicit groups, named comparisons.
* :mod:`~iras_drake.evaluation.composite` -- the composite skill score (fixed directions, shrinkage).
* :mod:`~iras_drake.evaluation.power` -- trainees per group for a chosen power (statsmodels).
* :mod:`~iras_drake.evaluation.skill` -- the evaluation of any dataset (``iras evaluate``);
  :mod:`~iras_drake.evaluation.run` its sources; :mod:`~iras_drake.evaluation.skill_report` its report.
* :mod:`~iras_drake.evaluation.metrics` -- motion metrics of a trial (pure; shared with
  :mod:`iras_drake.evaluation.assessment`).
* :mod:`~iras_drake.evaluation.stats` -- t-tests (Student / Welch), AUC, Spearman, group tables,
  bootstrap intervals with subjects resampled within groups.
* :mod:`~iras_drake.evaluation.rating` -- GOALS and the cholecystectomy checklist (Tables 2-1/2-2),
  rating-sheet files, aggregation as Tables 6-5/6-6.
* :mod:`~iras_drake.evaluation.pipeline` -- the thesis' evaluation of 6.1 (one expert, groups A/B).
* :mod:`~iras_drake.evaluation.study` -- the technical-evaluation study of 6.1.2 as a simulation
  (the training effect is a documented model).
* :mod:`~iras_drake.evaluation.report` -- the thesis-style HTML report with PNG plots (Jinja2).

Command line: ``iras evaluate`` and ``iras rate``.
"""
