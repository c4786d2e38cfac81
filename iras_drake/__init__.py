"""iras-drake: robot-assisted laparoscopic surgical training (the IRAS method) on Drake."""

__version__ = "0.1.0"
