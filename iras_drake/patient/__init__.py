"""The virtual patient (thesis 3.1, 5.3.1): cholecystectomy scene, tool library, tool-tissue force,
surgical events -- all pure (no Drake); the Drake systems are
:mod:`iras_drake.systems.patient_interaction` and :mod:`iras_drake.systems.patient_scene`, wired by
:func:`iras_drake.diagram.patient.add_patient`; the basic assessment is
:mod:`iras_drake.evaluation.assessment`.

Modules: :mod:`.landmarks` (named points and vectors), :mod:`.scene` (organs from a scene file),
:mod:`.volume` (organs from a labelled NIfTI volume), :mod:`.geometry` (signed distances),
:mod:`.tools` (the instruments), :mod:`.contact` (k_hap of eq 3.11 + damping, saturated),
:mod:`.interaction` (forces and events per sample),
:mod:`.config` (:class:`~iras_drake.patient.config.PatientConfig`).
"""
