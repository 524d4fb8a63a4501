"""One colour scheme: `warehouse render` and the dashboard both draw with `warehouse.palette`.

The dashboard's copy, api/static/palette.js, is the palette's `to_js()` written out; the dashboard's
modules and stylesheet take every floor and status colour from it, and `warehouse render` from the
Python module. (tests/e2e/test_dashboard.py checks the colours the browser actually draws.)
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.routes.pages import STATIC_DIR
from api.settings import Settings
from warehouse import palette, render

HEX = re.compile(r"#[0-9a-fA-F]{3,8}\b")


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    db = tmp_path_factory.mktemp("palette") / "palette.db"
    with TestClient(create_app(Settings(database_url=f"sqlite:///{db}", environment="test"))) as c:
        yield c


def _served_palette(text: str) -> dict[str, dict[str, str]]:
    match = re.search(r"export const PALETTE = (\{.*\});\s*$", text, re.S)
    assert match, "palette.js: no `export const PALETTE = {...};`"
    data: dict[str, dict[str, str]] = json.loads(match.group(1))
    return data


def test_the_dashboards_palette_is_the_python_one(pages: TestClient) -> None:
    on_disk = (STATIC_DIR / "palette.js").read_text(encoding="utf-8")
    assert on_disk == palette.to_js(), "api/static/palette.js is stale: run python -m warehouse.palette --write"
    served = pages.get("/static/palette.js")
    assert served.status_code == 200
    assert "javascript" in served.headers["content-type"]
    assert _served_palette(served.text) == palette.as_dict()


def test_render_and_dashboard_draw_the_same_colours() -> None:
    served = _served_palette((STATIC_DIR / "palette.js").read_text(encoding="utf-8"))
    drawn_by_render = {
        "floor": render.FLOOR_RGB, "grid": render.GRID_RGB, "shelf": render.SHELF_RGB,
        "shelf_edge": render.SHELF_EDGE_RGB, "desk": render.DESK_RGB, "desk_edge": render.DESK_EDGE_RGB,
        "goal": render.GOAL_RGB, "goal_edge": render.GOAL_EDGE_RGB, "human": render.HUMAN_RGB,
    }
    for name, colour in drawn_by_render.items():
        assert palette.rgb(served["cells"][name]) == colour, name
    for status in palette.ROBOT_STATUSES:
        assert palette.rgb(served["statuses"][status]) == render.STATUS_RGB[status], status


def test_the_dashboard_writes_no_colour_of_its_own_for_the_floor_or_a_status() -> None:
    view = (STATIC_DIR / "view.js").read_text(encoding="utf-8")
    assert 'import { PALETTE } from "./palette.js";' in view
    assert "export const STATUS_COLOURS = PALETTE.statuses;" in view
    for module in ("view.js", "map.js", "dashboard.js"):
        text = (STATIC_DIR / module).read_text(encoding="utf-8")
        assert not HEX.search(text), f"{module} writes a colour of its own: {HEX.search(text)}"
    css = (STATIC_DIR / "style.css").read_text(encoding="utf-8")
    names = {f"--{n.replace('_', '-')}" for n in (*palette.CELLS, *palette.STATUSES)}
    for rule in re.findall(r"([^{}]+)\{([^{}]*)\}", css):
        selector, body = rule
        if any(k in selector for k in ("#map", ".swatch", ".status-")):
            for used in re.findall(r"var\((--[a-z-]+)\)", body):
                assert used in names or used in ("--line", "--ink", "--muted"), (selector, used)
        if any(k in selector for k in (".shelf", ".desk", ".goal", ".human", "#map .route", ".swatch.")):
            for prop, value in re.findall(r"(fill|background|border(?:-top)?)\s*:\s*([^;]+)", body):
                assert not HEX.search(value), f"style.css {selector.strip()} {prop}: a colour not from the palette"
    for name in names:  # and none of the palette's properties is defined in the stylesheet itself
        assert f"{name}:" not in css, name


def test_python_m_palette_prints_the_module(capsys: pytest.CaptureFixture[str]) -> None:
    assert palette.main([]) == 0
    assert capsys.readouterr().out == palette.to_js()
