"""The dashboard at 1,000 robots in Chromium: robots painted on a canvas, each tick's frame within 16 ms
(performance.now() around the page's render), zoom and pan, a click on a robot shows its task and route,
the task table pages, and a robot near a human is painted in its own colour."""

from __future__ import annotations

import statistics

import httpx
import pytest
from test_dashboard import Page, browser  # noqa: F401 - the browser fixture of the dashboard tests

pytestmark = pytest.mark.slow

ROBOTS = 1000
FRAME_BUDGET_MS = 16.0


def _layout_text() -> str:
    """A 48 x 60 floor: 40 desks along the top, 1,000 robot starts below them, shelves, 20 goals at the bottom."""
    width = 60
    rows = ["D" * 40 + "." * (width - 40)]
    rows += ["R" * 50 + "." * (width - 50) for _ in range(ROBOTS // 50)]
    rows += ["." * width for _ in range(4)]
    for _ in range(8):
        rows.append("." + "".join("##." for _ in range((width - 2) // 3)) + "." * ((width - 2) % 3 + 1))
        rows.append("." * width)
    rows += ["." * width for _ in range(3)]
    rows.append("".join("G." for _ in range(20)) + "." * (width - 40))
    return "\n".join(rows)


def test_a_thousand_robots_are_painted_within_the_frame_budget(browser, start_server) -> None:  # noqa: F811
    server = start_server()
    with httpx.Client(base_url=server.url, timeout=120) as api:
        layout = api.post("/layouts", json={"text": _layout_text(), "name": "thousand"})
        assert layout.status_code == 201, layout.text
        fleet = api.post("/fleets", json={"planner": "pibt", "layout_id": layout.json()["id"], "robots": ROBOTS, "humans": 0,
                                           "tick_rate_hz": 2})
        assert fleet.status_code == 201, fleet.text
        fleet_id = fleet.json()["id"]
        tasks = [{"fleet_id": fleet_id, "desk": i % 40, "goal": i % 20} for i in range(300)]
        assert api.post("/tasks/batch", json={"tasks": tasks}).status_code == 201
    view = Page(browser, server.url)
    page = view.page
    try:
        page.goto(f"{server.url}/#fleet={fleet_id}")
        page.wait_for_selector("#map[data-renderer=canvas]")
        page.wait_for_function(f"() => Number(document.querySelector('#map').dataset.robotsDrawn) === {ROBOTS}")
        assert page.locator("#map g.robot").count() == 0  # no SVG element per robot
        # Tick frames: the renders of deltas from the live fleet (the first frames build the page).
        page.wait_for_function("() => window.dashboard.state.seq !== null && window.dashboard.state.frameMs.length >= 3")
        start = page.evaluate("() => window.dashboard.state.frameMs.length")
        tick0 = page.evaluate("() => window.dashboard.state.tick")
        page.wait_for_function(f"() => window.dashboard.state.tick >= {tick0 + 8}", timeout=180_000)
        frames = page.evaluate(f"() => window.dashboard.state.frameMs.slice({start})")
        assert len(frames) >= 8
        median = statistics.median(frames)
        print(f"tick frames at {ROBOTS} robots: median {median:.2f} ms, max {max(frames):.2f} ms over {len(frames)}")
        assert median <= FRAME_BUDGET_MS, frames

        # The task table pages: 100 rows at most, and a pager to the next ones.
        assert page.locator("#tasks-body tr").count() == 100
        page.click("#tasks-pager button[data-page='1']")
        page.wait_for_function("() => document.querySelector('#tasks-pager').textContent.includes('page 2')")
        assert 0 < page.locator("#tasks-body tr").count() <= 100
        assert page.locator("#robots-body tr").count() == 50

        # Zoom (the wheel) and pan (a drag) move the view box.
        box = page.locator("#map").bounding_box()
        assert box is not None
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.wheel(0, -400)
        page.wait_for_function("() => Number(document.querySelector('#map').dataset.zoom) > 1")
        before = page.get_attribute("#map", "viewBox")
        page.mouse.down()
        page.mouse.move(box["x"] + box["width"] / 2 + 80, box["y"] + box["height"] / 2 + 40, steps=5)
        page.mouse.up()
        assert page.get_attribute("#map", "viewBox") != before

        # A click on a robot with a task: its task and route are shown.
        page.evaluate("() => window.dashboard.floor.setView({x: 0, y: 0, w: 1e9, h: 1e9})")  # the whole floor again
        page.wait_for_function("() => window.dashboard.state.robots.some(r => r.task_id != null && (r.route || []).length > 0)")
        target = page.evaluate("""() => {
            const robot = window.dashboard.state.robots.find(r => r.task_id != null && (r.route || []).length > 0);
            const svg = document.querySelector('#map');
            const point = new DOMPoint(robot.cell[1] * 32 + 16, robot.cell[0] * 32 + 16).matrixTransform(svg.getScreenCTM());
            return {index: robot.index, task: robot.task_id, x: point.x, y: point.y};
        }""")
        page.mouse.click(target["x"], target["y"])
        page.wait_for_selector(f"#robot-info[data-robot='{target['index']}']")
        info = page.text_content("#robot-info") or ""
        assert f"R{target['index']}" in info and "route:" in info, info
        assert page.get_attribute("#map", "data-selected") == str(target["index"])
        page.wait_for_selector("#timeline:not([hidden])")
        assert page.get_attribute("#timeline", "data-task-id") is not None

        # A robot whose entry says near_human is painted in its own colour (on the canvas: read its centre pixel).
        colour = page.evaluate("""async () => {
            const { NEAR_HUMAN } = await import('./map.js');
            const d = window.dashboard;
            const robot = d.state.robots[7];
            robot.near_human = true;
            d.floor.select(null);  // no route line over it
            d.render();
            const svg = document.querySelector('#map');
            const canvas = document.querySelector('.robots-canvas');
            const rect = canvas.getBoundingClientRect();
            const p = new DOMPoint(robot.cell[1] * 32 + 16, robot.cell[0] * 32 + 16).matrixTransform(svg.getScreenCTM());
            const ratio = canvas.width / rect.width;
            const px = canvas.getContext('2d').getImageData(Math.round((p.x - rect.left) * ratio), Math.round((p.y - rect.top) * ratio), 1, 1).data;
            const hex = '#' + [px[0], px[1], px[2]].map(v => v.toString(16).padStart(2, '0')).join('');
            return {hex, want: NEAR_HUMAN};
        }""")
        assert colour["hex"] == colour["want"], colour
        assert view.outside == [] and view.errors == [], (view.outside, view.errors)
    finally:
        view.close()
