"""The first schema: trainees, sessions, trials (file path and checksum), metrics and scores.

Revision ID: 0001_first_schema
Revises:
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001_first_schema"
down_revision = None
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "trainees",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("pseudonym", sa.String(120), nullable=False, unique=True),
        sa.Column("group_label", sa.String(60), nullable=True),
        sa.Column("created_at", TZ, nullable=False),
    )
    op.create_table(
        "sessions",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("trainee_id", sa.Integer, sa.ForeignKey("trainees.id", ondelete="CASCADE"), nullable=False),
        sa.Column("out_dir", sa.Text, nullable=False),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("config", sa.Text, nullable=False),
        sa.Column("started_at", TZ, nullable=False),
        sa.Column("finished_at", TZ, nullable=True),
    )
    op.create_index("ix_sessions_trainee_id", "sessions", ["trainee_id"])
    op.create_table(
        "trials",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("session_id", sa.Integer, sa.ForeignKey("sessions.id", ondelete="CASCADE"), nullable=False),
        sa.Column("trainee_id", sa.Integer, sa.ForeignKey("trainees.id", ondelete="CASCADE"), nullable=False),
        sa.Column("number", sa.Integer, nullable=False),
        sa.Column("phase", sa.String(30), nullable=False),
        sa.Column("file", sa.Text, nullable=False),
        sa.Column("checksum", sa.String(64), nullable=False),
        sa.Column("duration_s", sa.Float, nullable=False),
        sa.Column("recorded_at", TZ, nullable=False),
        sa.UniqueConstraint("session_id", "number", name="uq_trials_session_number"),
    )
    op.create_index("ix_trials_trainee_id", "trials", ["trainee_id"])
    for name, extra in (
        ("metrics", [sa.Column("unit", sa.String(20), nullable=False)]),
        (
            "scores",
            [
                sa.Column("expert_model", sa.String(200), nullable=False),
                sa.Column("expert_model_version", sa.String(80), nullable=False),
            ],
        ),
    ):
        op.create_table(
            name,
            sa.Column("id", sa.Integer, primary_key=True),
            sa.Column("trial_id", sa.Integer, sa.ForeignKey("trials.id", ondelete="CASCADE"), nullable=False),
            sa.Column("exercise", sa.String(60), nullable=False),
            sa.Column("name", sa.String(80), nullable=False),
            sa.Column("value", sa.Float, nullable=False),
            *extra,
        )
        op.create_index(f"ix_{name}_trial", name, ["trial_id"])


def downgrade() -> None:
    for name in ("scores", "metrics", "trials", "sessions", "trainees"):
        op.drop_table(name)
