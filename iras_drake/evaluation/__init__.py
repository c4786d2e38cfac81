"""Skill evaluation (thesis chapter 6): how good is a trainee, and does training work?

* :mod:`~iras_drake.evaluation.features` -- observation features O_st of eq 6.1.
* :mod:`~iras_drake.evaluation.expert_model` -- one Gaussian HMM per subtask trained on the expert;
  scores raw, per frame and Megali-normalised (eq 2.24-2.26); Table 6-1 ranking; JSON model files.
* :mod:`~iras_drake.evaluation.metrics` -- motion metrics of a trial (pure; shared with
  :mod:`iras_drake.evaluation.assessment`).
* :mod:`~iras_drake.evaluation.stats` -- t-tests (Student / Welch), AUC, Spearman, group tables.
* :mod:`~iras_drake.evaluation.rating` -- GOALS and the cholecystectomy checklist (Tables 2-1/2-2),
  rating-sheet files, aggregation as Tables 6-5/6-6.
* :mod:`~iras_drake.evaluation.pipeline` -- the whole evaluation of 6.1 on a set of trials.
* :mod:`~iras_drake.evaluation.study` -- the technical-evaluation study of 6.1.2 as a simulation
  (the training effect is a documented model).
* :mod:`~iras_drake.evaluation.report` -- the HTML report with PNG plots.

Command line: ``iras evaluate`` and ``iras rate``.
"""
