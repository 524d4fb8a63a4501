"""Layouts: parsed and validated by warehouse.layout, stored once per distinct text."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.errors import Invalid, NotFound
from api.models import LayoutRow
from warehouse.layout import Layout, LayoutError, default_layout, parse_layout


def check_layout_size(text: str, max_cells: int, field: str = "text") -> None:
    """Refuse, before parsing, a layout of more than `max_cells` cells (rows x widest row, comments left out)."""
    rows = width = 0
    for line in text.splitlines():
        stripped = line.rstrip()
        if stripped.startswith(";"):
            continue
        rows += 1
        width = max(width, len(stripped))
    if rows * width > max_cells:
        raise Invalid(
            f"the layout has up to {rows} x {width} = {rows * width} cells, more than the limit of {max_cells} "
            "(WAREHOUSE_MAX_LAYOUT_CELLS)", field=field,
        )


def parse_or_422(text: str, field: str = "text") -> Layout:
    try:
        return parse_layout(text)
    except LayoutError as exc:
        raise Invalid(str(exc), field=field, line=exc.line, column=exc.column) from None


def store_layout(session: Session, layout: Layout, name: str | None = None) -> tuple[LayoutRow, bool]:
    """The row of `layout`, created if new; returns (row, created)."""
    row = session.scalar(select(LayoutRow).where(LayoutRow.sha256 == layout.sha256))
    if row is not None:
        return row, False
    row = LayoutRow(
        name=name or layout.name, text=layout.text, sha256=layout.sha256, height=layout.height,
        width=layout.width, n_desks=len(layout.desks), n_goals=len(layout.goals), n_shelves=len(layout.shelves),
        n_robot_starts=len(layout.robot_starts), n_human_starts=len(layout.human_starts),
    )
    session.add(row)
    session.flush()
    return row, True


def create_layout(session: Session, text: str, name: str | None, max_cells: int = 250_000) -> tuple[LayoutRow, bool]:
    check_layout_size(text, max_cells)
    layout = parse_or_422(text)
    row, created = store_layout(session, layout, name or "custom")
    session.commit()
    return row, created


def default_layout_row(session: Session) -> LayoutRow:
    row, _ = store_layout(session, default_layout(), "default")
    return row


def list_layouts(session: Session) -> list[LayoutRow]:
    return list(session.scalars(select(LayoutRow).order_by(LayoutRow.id)))


def get_layout(session: Session, layout_id: int, field: str = "layout_id") -> LayoutRow:
    row = session.get(LayoutRow, layout_id)
    if row is None:
        raise NotFound(f"no layout with id {layout_id}", field=field)
    return row
