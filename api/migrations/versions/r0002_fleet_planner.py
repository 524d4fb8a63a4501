"""fleets choose their planner; a baseline fleet needs no policy

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-12 07:10:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Batch mode: ALTER statements on PostgreSQL; on SQLite, which cannot drop a NOT NULL, the table is
    # recreated and its rows copied (api.db runs migrations with SQLite's foreign keys off for this).
    with op.batch_alter_table("fleets", schema=None) as batch_op:
        batch_op.add_column(sa.Column("planner", sa.String(length=20), nullable=False, server_default="qtable"))
        batch_op.alter_column("policy_id", existing_type=sa.Integer(), nullable=True)


def downgrade() -> None:
    fleets = sa.table("fleets", sa.column("id", sa.Integer()), sa.column("policy_id", sa.Integer()))
    without = op.get_bind().scalar(sa.select(sa.func.count()).select_from(fleets).where(fleets.c.policy_id.is_(None)))
    if without:
        raise RuntimeError(
            f"cannot downgrade below 0002: {without} fleet(s) run the baseline planner without a policy; delete them first"
        )
    with op.batch_alter_table("fleets", schema=None) as batch_op:
        batch_op.alter_column("policy_id", existing_type=sa.Integer(), nullable=False)
        batch_op.drop_column("planner")
