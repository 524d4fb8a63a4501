"""fleets may carry priorities (path length, safety, energy): their planner's route costs and their MinDist

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-23 21:00:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("fleets", schema=None) as batch_op:
        batch_op.add_column(sa.Column("priorities", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("fleets", schema=None) as batch_op:
        batch_op.drop_column("priorities")
