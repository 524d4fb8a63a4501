"""fleets carry every robot's state of their last written tick in one column (robot_state)

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-23 21:00:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("fleets", schema=None) as batch_op:
        batch_op.add_column(sa.Column("robot_state", sa.Text(), nullable=True))


def downgrade() -> None:
    # Batch mode: SQLite drops a column by recreating the table and copying its rows.
    with op.batch_alter_table("fleets", schema=None) as batch_op:
        batch_op.drop_column("robot_state")
