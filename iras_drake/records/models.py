"""The trainee-records schema (SQLAlchemy 2 declarative models), at the newest revision.

The tables (see docs/architecture.md, "Trainee records"):

- ``trainees``: a pseudonymous name (never a real name is required), a group and a cohort.
- ``sessions``: one training session of one trainee: the exercise and guidance level the
  curriculum chose, the session folder, when it started and finished.
- ``trials``: one recorded trial: phase, the trial file's path and SHA-256 checksum (the frames
  stay in the file), duration (s).
- ``metrics``: every motion metric of a trial, per exercise (subtask; ``""`` = the whole trial),
  with its SI unit.
- ``scores``: every skill score of a trial, with the identity and version of the expert model.
- ``expert_references``: the expert cohort's mean and standard deviation of a metric on an
  exercise (the proficiency criterion and the dashboard's expert band).
- ``proficiency``: per trainee and exercise, the status the curriculum derived from the record.

Every migration in ``iras_drake/records/migrations/versions`` writes these tables by hand (no
autogeneration at run time); a test checks that the newest revision equals these models.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import DateTime, Float, ForeignKey, Index, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


def utcnow() -> datetime:
    """The current time in UTC (stored timezone-aware)."""
    return datetime.now(UTC)


class Base(DeclarativeBase):
    """Declarative base of the records schema."""


class Trainee(Base):
    __tablename__ = "trainees"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    pseudonym: Mapped[str] = mapped_column(String(120), unique=True, nullable=False)
    group: Mapped[str | None] = mapped_column("group_label", String(60), nullable=True)
    cohort: Mapped[str | None] = mapped_column(String(60), nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), nullable=False)


class Session(Base):
    __tablename__ = "sessions"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    trainee_id: Mapped[int] = mapped_column(
        ForeignKey("trainees.id", ondelete="CASCADE"), nullable=False, index=True
    )
    exercise: Mapped[str | None] = mapped_column(String(60), nullable=True)
    level: Mapped[str | None] = mapped_column(String(40), nullable=True)
    out_dir: Mapped[str] = mapped_column(Text, nullable=False)
    status: Mapped[str] = mapped_column(String(20), nullable=False)
    config: Mapped[str] = mapped_column(Text, nullable=False)
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), nullable=False)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class Trial(Base):
    __tablename__ = "trials"
    __table_args__ = (UniqueConstraint("session_id", "number", name="uq_trials_session_number"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"), nullable=False)
    trainee_id: Mapped[int] = mapped_column(
        ForeignKey("trainees.id", ondelete="CASCADE"), nullable=False, index=True
    )
    number: Mapped[int] = mapped_column(Integer, nullable=False)
    phase: Mapped[str] = mapped_column(String(30), nullable=False)
    file: Mapped[str] = mapped_column(Text, nullable=False)
    checksum: Mapped[str] = mapped_column(String(64), nullable=False)
    duration_s: Mapped[float] = mapped_column(Float, nullable=False)
    recorded_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), nullable=False)


class _TrialFigure:
    """Columns of one figure of one trial on one exercise (metrics and scores)."""

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), nullable=False)
    exercise: Mapped[str] = mapped_column(String(60), nullable=False)
    name: Mapped[str] = mapped_column(String(80), nullable=False)
    value: Mapped[float] = mapped_column(Float, nullable=False)


class Metric(_TrialFigure, Base):
    __tablename__ = "metrics"
    __table_args__ = (Index("ix_metrics_trial", "trial_id"),)
    unit: Mapped[str] = mapped_column(String(20), nullable=False)


class Score(_TrialFigure, Base):
    __tablename__ = "scores"
    __table_args__ = (Index("ix_scores_trial", "trial_id"),)
    expert_model: Mapped[str] = mapped_column(String(200), nullable=False)
    expert_model_version: Mapped[str] = mapped_column(String(80), nullable=False)


class ExpertReference(Base):
    __tablename__ = "expert_references"
    __table_args__ = (
        UniqueConstraint(
            "expert_model", "expert_model_version", "exercise", "metric", name="uq_expert_references"
        ),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    expert_model: Mapped[str] = mapped_column(String(200), nullable=False)
    expert_model_version: Mapped[str] = mapped_column(String(80), nullable=False)
    exercise: Mapped[str] = mapped_column(String(60), nullable=False)
    metric: Mapped[str] = mapped_column(String(80), nullable=False)
    mean: Mapped[float] = mapped_column(Float, nullable=False)
    sd: Mapped[float] = mapped_column(Float, nullable=False)
    n: Mapped[int] = mapped_column(Integer, nullable=False)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), nullable=False)


class Proficiency(Base):
    __tablename__ = "proficiency"
    trainee_id: Mapped[int] = mapped_column(ForeignKey("trainees.id", ondelete="CASCADE"), primary_key=True)
    exercise: Mapped[str] = mapped_column(String(60), primary_key=True)
    status: Mapped[str] = mapped_column(String(20), nullable=False)
    level: Mapped[str] = mapped_column(String(40), nullable=False)
    consecutive_passes: Mapped[int] = mapped_column(Integer, nullable=False)
    tests: Mapped[int] = mapped_column(Integer, nullable=False)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), nullable=False)
