"""The patient's named landmarks: :mod:`iras_drake.data.landmarks` (kept there, below both the
synthetic surgeons and the patient, so neither package imports the other in a circle)."""

from iras_drake.data.landmarks import Landmarks, default_landmarks

__all__ = ["Landmarks", "default_landmarks"]
