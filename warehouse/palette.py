"""The one colour scheme of the warehouse's pictures: `warehouse render` and the live dashboard.

`warehouse.render` reads the colours from here; the dashboard reads them from
``api/static/palette.js``, which is this module's `to_js()` written out (a test
checks the two are equal; ``python -m warehouse.palette --write`` rewrites the
file). Colours are ``#rrggbb`` strings; `rgb` turns one into a (red, green, blue) tuple.

Cells: floor and grid lines, shelves, desks and goals (a fill and the edge drawn
around it), humans. Statuses: a robot's (idle, assigned, picking, delivering,
returning) and a task's (those and queued, completed, cancelled, failed); a robot
on the map is drawn in the colour of its status in both pictures.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from types import MappingProxyType
from typing import Final

__all__ = ["CELLS", "STATUSES", "ROBOT_STATUSES", "rgb", "as_dict", "to_js", "JS_PATH"]

CELLS: Final = MappingProxyType({
    "floor": "#f8fafc",
    "grid": "#cbd5e1",
    "shelf": "#78350f",
    "shelf_edge": "#451a03",
    "desk": "#dbeafe",
    "desk_edge": "#2563eb",
    "goal": "#dcfce7",
    "goal_edge": "#16a34a",
    "human": "#e11d48",
    "human_head": "#fff1f2",
    "near_human": "#111827",
    "text": "#0f172a",
    "panel": "#ffffff",
})
"""Colour of each kind of cell and of the picture around the floor."""

STATUSES: Final = MappingProxyType({
    "idle": "#64748b",
    "queued": "#94a3b8",
    "assigned": "#d97706",
    "picking": "#2563eb",
    "delivering": "#9333ea",
    "returning": "#0d9488",
    "completed": "#16a34a",
    "cancelled": "#6b7280",
    "failed": "#dc2626",
})
"""Colour of each task status; a robot takes the colour of the status of its task."""

ROBOT_STATUSES: Final = ("idle", "assigned", "picking", "delivering", "returning")
"""The statuses a robot on the floor can be in (the others end a task)."""

_HEX = re.compile(r"#[0-9a-f]{6}")
JS_PATH: Final = Path(__file__).resolve().parent.parent / "api" / "static" / "palette.js"
"""Where the dashboard's copy lives in a source checkout."""


def rgb(colour: str) -> tuple[int, int, int]:
    """``"#rrggbb"`` as a (red, green, blue) tuple of 0-255 integers."""
    if not isinstance(colour, str) or not _HEX.fullmatch(colour):
        raise ValueError(f"colour: expected '#rrggbb' in lower-case hex, got {colour!r}")
    return (int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16))


def as_dict() -> dict[str, dict[str, str]]:
    """The scheme as plain JSON data: ``{"cells": {...}, "statuses": {...}}``."""
    return {"cells": dict(CELLS), "statuses": dict(STATUSES)}


def to_js() -> str:
    """The text of ``api/static/palette.js``: the scheme as an ES module the dashboard imports."""
    body = json.dumps(as_dict(), indent=2)
    return (
        "// The colour scheme shared with `warehouse render`. Generated from warehouse/palette.py\n"
        "// by `python -m warehouse.palette --write`; edit that file, not this one.\n\n"
        f"export const PALETTE = {body};\n"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m warehouse.palette", description="Print (or --write) api/static/palette.js from this palette."
    )
    parser.add_argument("--write", action="store_true", help=f"rewrite {JS_PATH} instead of printing it")
    args = parser.parse_args(argv)
    if args.write:
        JS_PATH.write_text(to_js(), encoding="utf-8")
    else:
        sys.stdout.write(to_js())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
