"""tasks record their route: cells moved, turns, smallest distance to a human

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-23 18:00:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS = ("route_length", "route_turns", "route_human_min")


def upgrade() -> None:
    with op.batch_alter_table("tasks", schema=None) as batch_op:
        for name in COLUMNS:
            batch_op.add_column(sa.Column(name, sa.Double(), nullable=True))


def downgrade() -> None:
    # Batch mode: SQLite drops a column by recreating the table and copying its rows.
    with op.batch_alter_table("tasks", schema=None) as batch_op:
        for name in reversed(COLUMNS):
            batch_op.drop_column(name)
