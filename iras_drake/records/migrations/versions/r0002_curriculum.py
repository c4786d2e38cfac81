"""The curriculum: cohorts, the exercise and guidance level of a session, the expert cohort's
reference figures and the proficiency status per trainee and exercise.

Revision ID: 0002_curriculum
Revises: 0001_first_schema
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002_curriculum"
down_revision = "0001_first_schema"
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    with op.batch_alter_table("trainees") as t:
        t.add_column(sa.Column("cohort", sa.String(60), nullable=True))
    with op.batch_alter_table("sessions") as t:
        t.add_column(sa.Column("exercise", sa.String(60), nullable=True))
        t.add_column(sa.Column("level", sa.String(40), nullable=True))
    op.create_table(
        "expert_references",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("expert_model", sa.String(200), nullable=False),
        sa.Column("expert_model_version", sa.String(80), nullable=False),
        sa.Column("exercise", sa.String(60), nullable=False),
        sa.Column("metric", sa.String(80), nullable=False),
        sa.Column("mean", sa.Float, nullable=False),
        sa.Column("sd", sa.Float, nullable=False),
        sa.Column("n", sa.Integer, nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.UniqueConstraint(
            "expert_model", "expert_model_version", "exercise", "metric", name="uq_expert_references"
        ),
    )
    op.create_table(
        "proficiency",
        sa.Column(
            "trainee_id", sa.Integer, sa.ForeignKey("trainees.id", ondelete="CASCADE"), primary_key=True
        ),
        sa.Column("exercise", sa.String(60), primary_key=True),
        sa.Column("status", sa.String(20), nullable=False),
        sa.Column("level", sa.String(40), nullable=False),
        sa.Column("consecutive_passes", sa.Integer, nullable=False),
        sa.Column("tests", sa.Integer, nullable=False),
        sa.Column("updated_at", TZ, nullable=False),
    )


def downgrade() -> None:
    op.drop_table("proficiency")
    op.drop_table("expert_references")
    with op.batch_alter_table("sessions") as t:
        t.drop_column("level")
        t.drop_column("exercise")
    with op.batch_alter_table("trainees") as t:
        t.drop_column("cohort")
