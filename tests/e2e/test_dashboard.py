"""The dashboard in a real browser: Debian's headless Chromium driven by Playwright, against uvicorn.

The browser is the system's /usr/bin/chromium (`make test` installs it with
scripts/ensure_chromium.sh); Playwright never downloads one. Every request the
page makes to another host is refused and recorded: the page must need none.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

from warehouse import palette
from warehouse.layout import Layout, default_layout

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
TIMEOUT_MS = 60_000
LIFECYCLE = ["queued", "assigned", "picking", "delivering", "returning", "completed"]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def browser() -> Iterator:  # type: ignore[type-arg]
    if not (os.path.exists(CHROMIUM) or shutil.which("chromium")):
        pytest.fail(f"{CHROMIUM} not found: run scripts/ensure_chromium.sh (make test does) or apt-get install chromium", pytrace=False)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


class Page:
    """A browser page on one server, with every outside request refused and recorded, and console errors kept."""

    def __init__(self, browser, base_url: str, viewport: dict[str, int] | None = None) -> None:  # type: ignore[no-untyped-def]
        self.context = browser.new_context(viewport=viewport or {"width": 1440, "height": 900})
        self.page = self.context.new_page()
        self.page.set_default_timeout(TIMEOUT_MS)
        self.outside: list[str] = []
        self.errors: list[str] = []
        self.failed: list[tuple[str, int]] = []
        host = urlsplit(base_url).netloc

        def guard(route) -> None:  # type: ignore[no-untyped-def]
            if urlsplit(route.request.url).netloc != host:
                self.outside.append(route.request.url)
                route.abort()
            else:
                route.continue_()

        self.context.route("**/*", guard)
        self.page.on("pageerror", lambda exc: self.errors.append(f"page error: {exc}"))
        # Answers >= 400 are kept apart (the browser also logs each one on the console).
        self.page.on("response", lambda r: self.failed.append((urlsplit(r.url).path, r.status)) if r.status >= 400 else None)
        self.page.on(
            "console",
            lambda m: self.errors.append(f"console: {m.text}")
            if m.type == "error" and not m.text.startswith("Failed to load resource") else None,
        )

    def close(self) -> None:
        self.context.close()


def _robots_drawn(page) -> list[tuple[str, str, str]]:  # type: ignore[no-untyped-def]
    return [tuple(r) for r in page.eval_on_selector_all(
        "#map g.robot", "els => els.map(e => [e.dataset.index, e.dataset.row, e.dataset.col])"
    )]


def _baseline_fleet(server, robots: int = 2, humans: int = 2, rate: float = 10.0, key: str | None = None) -> dict:  # type: ignore[no-untyped-def,type-arg]
    headers = {"X-API-Key": key} if key else {}
    with httpx.Client(base_url=server.url, headers=headers, timeout=10) as api:
        layout = api.post("/layouts", json={"text": default_layout().text, "name": "default"}).json()
        r = api.post("/fleets", json={"planner": "baseline", "layout_id": layout["id"], "robots": robots, "humans": humans, "tick_rate_hz": rate})
        assert r.status_code == 201, r.text
        return r.json()


def _create_task_through_form(page, desk: int, goal: int, priority: int = 0) -> int:  # type: ignore[no-untyped-def]
    page.select_option("#task-desk", str(desk))
    page.select_option("#task-goal", str(goal))
    page.fill("#task-priority", str(priority))
    before = page.text_content("#form-result") or ""
    page.click("#task-submit")
    page.wait_for_function("before => document.querySelector('#form-result').textContent !== before", arg=before)
    text = page.text_content("#form-result") or ""
    assert text.startswith("Task #"), text
    return int(text.split("#")[1].split()[0])


def test_live_map_task_form_cancel_and_timeline(browser, start_server, tmp_path: Path) -> None:
    server = start_server()
    # 3 ticks a second: a delivery takes some 15 s, time enough for the form and the Cancel button
    # to be used while the tasks are still active on a busy machine.
    fleet = _baseline_fleet(server, robots=2, humans=2, rate=3.0)
    layout = default_layout()
    view = Page(browser, server.url)
    page = view.page
    try:
        page.goto(f"{server.url}/")
        page.wait_for_selector("#connection[data-state=live]")
        page.wait_for_function("() => Number(document.querySelector('#map').dataset.tick) > 0")
        # The floor: numbered desks and goals, the robots and humans of the fleet, the planner in use.
        assert page.locator("#map g.desk").count() == len(layout.desks)
        assert page.locator("#map g.goal").count() == len(layout.goals)
        assert page.text_content("#map g.goal[data-number='2'] text") == "G2"
        assert page.locator("#map g.robot").count() == 2
        assert page.locator("#map g.human").count() == 2
        assert "baseline" in (page.text_content("#planner") or "")
        assert page.input_value("#fleet-select") == str(fleet["id"])

        # A task through the form appears in the table; robots move on the map while it runs.
        # (The robots are read before the first task: it may be done, and its robot back at its desk,
        # before the next steps are over; that robot ends on another cell than it starts on.)
        before = _robots_drawn(page)
        first = _create_task_through_form(page, desk=0, goal=1)
        page.wait_for_selector(f"#tasks-body tr[data-task-id='{first}']")
        second = _create_task_through_form(page, desk=1, goal=2, priority=1)
        page.click(f"#tasks-body tr[data-task-id='{second}'] button[data-cancel]")
        page.wait_for_selector(f"#tasks-body tr[data-task-id='{second}'][data-status='cancelled']")
        page.wait_for_function(
            "before => JSON.stringify([...document.querySelectorAll('#map g.robot')]"
            ".map(e => [e.dataset.index, e.dataset.row, e.dataset.col])) !== JSON.stringify(before)",
            arg=[list(r) for r in before],
        )
        assert _robots_drawn(page) != before
        # The state and the map read in one go, after a render (a tick may arrive between two reads).
        state_cells, drawn_cells = page.evaluate(
            "() => { window.dashboard.render(); return [window.dashboard.state.robots.map(r => r.cell),"
            " [...document.querySelectorAll('#map g.robot')].map(e => [Number(e.dataset.row), Number(e.dataset.col)])]; }"
        )
        assert sorted(tuple(c) for c in state_cells) == sorted(tuple(c) for c in drawn_cells)

        page.wait_for_selector(f"#tasks-body tr[data-task-id='{first}'][data-status='completed']", timeout=TIMEOUT_MS)
        assert int(page.text_content("#c-deliveries") or 0) >= 1
        assert float(page.text_content("#c-rate") or "nan") > 0  # deliveries per 100 ticks, over the ticks seen
        assert page.locator("#robots-body tr").count() == 2
        assert page.text_content("#c-collisions") == "0"
        with httpx.Client(base_url=server.url) as api:
            assert api.get(f"/tasks/{second}").json()["status"] == "cancelled"
            assert api.get(f"/tasks/{first}").json()["status"] == "completed"

        # The timeline of a task, on click.
        page.click(f"#tasks-body tr[data-task-id='{first}']")
        page.wait_for_selector(f"#timeline[data-task-id='{first}'] #timeline-list li[data-status='completed']")
        steps = page.eval_on_selector_all("#timeline-list li", "els => els.map(e => e.dataset.status)")
        assert steps == LIFECYCLE
        page.click(f"#tasks-body tr[data-task-id='{second}']")
        page.wait_for_selector(f"#timeline[data-task-id='{second}'] #timeline-list li[data-status='cancelled']")

        # Fleet controls: with POST /fleets/{id}/stop and /start, they stop and start the fleet;
        # on a service without them, the page says so and keeps running.
        paths = httpx.get(f"{server.url}/openapi.json").json()["paths"]
        tick_before = int(page.get_attribute("#map", "data-tick") or 0)
        if "/fleets/{fleet_id}/stop" in paths:
            page.click("#stop-btn")
            page.wait_for_selector("#fleet-status[data-status='stopped']")
            page.click("#start-btn")
            page.wait_for_selector("#fleet-status[data-status='running']")
        else:
            page.click("#stop-btn")
            page.wait_for_selector("#notice[data-kind='warn']:not([hidden])")
            assert "cannot stop" in (page.text_content("#notice") or "")
        page.wait_for_function("before => Number(document.querySelector('#map').dataset.tick) > before", arg=tick_before)

        page.screenshot(path=str(tmp_path / "dashboard.png"))
        assert view.outside == [], f"the page fetched from outside the service: {view.outside}"
        assert view.errors == [], view.errors
        expected = set() if "/fleets/{fleet_id}/stop" in paths else {f"/fleets/{fleet['id']}/stop"}
        assert {path for path, _ in view.failed} == expected, view.failed
    finally:
        view.close()


def test_the_page_asks_for_the_key_once_per_tab(browser, start_server) -> None:
    key = "dashboard-test-key-4711"
    server = start_server(WAREHOUSE_API_KEY=key, WAREHOUSE_LOG_LEVEL="info")
    _baseline_fleet(server, robots=1, humans=1, rate=10.0, key=key)
    view = Page(browser, server.url)
    page = view.page
    try:
        page.goto(f"{server.url}/dashboard")
        page.wait_for_selector("#key-dialog[open]")
        page.fill("#key-dialog input[name=key]", "not-the-key")
        page.click("#key-dialog button[type=submit]")
        page.wait_for_selector("#key-dialog[open] .why:not([hidden])")
        assert "refused" in (page.text_content("#key-dialog .why") or "")
        page.fill("#key-dialog input[name=key]", key)
        page.click("#key-dialog button[type=submit]")
        page.wait_for_selector("#connection[data-state=live]")
        page.wait_for_function("() => Number(document.querySelector('#map').dataset.tick) > 0")
        assert page.evaluate("sessionStorage.getItem('warehouse.apiKey')") == key
        # Kept for the tab: a reload does not ask again.
        page.reload()
        page.wait_for_selector("#connection[data-state=live]")
        assert page.locator("#key-dialog[open]").count() == 0
        page.wait_for_function("() => Number(document.querySelector('#map').dataset.tick) > 0")
        # Another tab (a fresh context) has no key and asks.
        other = Page(browser, server.url)
        try:
            other.page.goto(f"{server.url}/")
            other.page.wait_for_selector("#key-dialog[open]")
        finally:
            other.close()
        assert view.outside == []
    finally:
        view.close()
    log = server.log_text()
    # The stream was opened with the key as a subprotocol: no key in its URL (only the delta stream's query), and none
    # anywhere in the log.
    assert 'WebSocket /fleets/1/stream?deltas=true" [accepted]' in log
    assert "api_key=" not in log
    assert key not in log


def test_docs_and_redoc_render_offline(browser, start_server) -> None:
    server = start_server()
    view = Page(browser, server.url)
    page = view.page
    try:
        page.goto(f"{server.url}/docs")
        page.wait_for_selector(".swagger-ui .info .title")
        assert "Warehouse delivery service" in (page.text_content(".swagger-ui .info .title") or "")
        page.wait_for_selector(".swagger-ui .opblock-tag-section")
        assert "/fleets/{fleet_id}/stream" in (page.text_content(".swagger-ui .info .description") or "")
        page.goto(f"{server.url}/redoc")
        page.wait_for_selector("redoc h1, [role=main] h1, h1")
        page.wait_for_function("() => document.body.innerText.includes('Live stream')")
        assert "Warehouse delivery service" in page.inner_text("body")
        assert view.outside == [], f"the docs fetched from outside the service: {view.outside}"
    finally:
        view.close()
    # Every asset the docs pages name is served by the package.
    html = httpx.get(f"{server.url}/docs").text + httpx.get(f"{server.url}/redoc").text
    for asset in ("swagger-ui/swagger-ui-bundle.js", "swagger-ui/swagger-ui.css", "redoc/redoc.standalone.js"):
        assert f"/static/vendor/{asset}" in html
        assert httpx.get(f"{server.url}/static/vendor/{asset}").status_code == 200
    assert "cdn.jsdelivr" not in html and "fonts.googleapis" not in html
    spec = httpx.get(f"{server.url}/openapi.json").json()
    assert "WS /fleets/{fleet_id}/stream" in spec["info"]["description"]


def _rgb_css(colour: str) -> str:
    r, g, b = palette.rgb(colour)
    return f"rgb({r}, {g}, {b})"


def _shortest_path(layout: Layout, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
    """The cells after `start` up to `goal` on a shortest 4-connected path around the shelves."""
    before: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == goal:
            break
        r, c = cell
        for nxt in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nxt[0] < layout.height and 0 <= nxt[1] < layout.width and nxt not in layout.shelves and nxt not in before:
                before[nxt] = cell
                queue.append(nxt)
    path = [goal]
    while before[path[-1]] != start:
        path.append(before[path[-1]])  # type: ignore[arg-type]
    return path[::-1]


def test_map_draws_each_robots_planned_route_in_the_shared_colours(browser, start_server) -> None:
    """A snapshot and a tick with `route` per robot (stream mocked): a polyline through exactly those
    cells; no route, an empty one or one that cuts through a shelf never draws a line through shelves."""
    server = start_server()
    fleet = _baseline_fleet(server, robots=3, humans=1, rate=10.0)
    layout = default_layout()
    # Stopped, so that the page's own GET /fleets/{id} shows no later tick than the snapshot sent below.
    assert httpx.post(f"{server.url}/fleets/{fleet['id']}/stop").status_code == 200
    detail = httpx.get(f"{server.url}/fleets/{fleet['id']}").json()
    starts = [tuple(r["cell"]) for r in detail["robots"]]
    # Robot 0: a route around the shelves to a goal that a straight line would reach through a shelf.

    def crosses_a_shelf(goal: tuple[int, int]) -> bool:
        (r0, c0), (r1, c1) = starts[0], goal
        return bool({(round(r0 + (r1 - r0) * t / 64), round(c0 + (c1 - c0) * t / 64)) for t in range(65)} & layout.shelves)

    goal = next(g for g in layout.goals if crosses_a_shelf(g))
    route = _shortest_path(layout, starts[0], goal)
    # Robot 1: a route whose third step is a shelf: drawn up to the cell before it.
    shelf = sorted(layout.shelves)[0]
    beside = next(n for n in ((shelf[0] - 1, shelf[1]), (shelf[0] + 1, shelf[1])) if n not in layout.shelves)
    to_beside = _shortest_path(layout, starts[1], beside) if beside != starts[1] else []
    bad_route = [*to_beside, shelf, (shelf[0] + 1, shelf[1])]
    detail["robots"][0]["route"] = [list(c) for c in route]
    detail["robots"][0]["status"] = "delivering"
    detail["robots"][1]["route"] = [list(c) for c in bad_route]
    detail["robots"][2].pop("route", None)  # robot 2: no route at all

    sockets: list = []  # type: ignore[type-arg]
    view = Page(browser, server.url)
    page = view.page
    try:
        page.route_web_socket("**/fleets/*/stream?*", lambda ws: sockets.append(ws))
        page.goto(f"{server.url}/")
        page.wait_for_selector("#connection[data-state=live]")
        sockets[0].send(json.dumps({"type": "snapshot", "fleet": detail, "last_event": None}))
        page.wait_for_selector("#map polyline.route[data-robot='0']")

        def drawn(robot: int) -> tuple[list[tuple[int, int]], list[tuple[float, float]]]:
            node = page.locator(f"#map polyline.route[data-robot='{robot}']")
            cells = [tuple(c) for c in json.loads(node.get_attribute("data-cells") or "[]")]
            points = [tuple(float(v) for v in p.split(",")) for p in (node.get_attribute("points") or "").split()]
            return cells, points  # type: ignore[return-value]

        cells, points = drawn(0)
        assert cells == route
        assert points == [(c * 32 + 16.0, r * 32 + 16.0) for r, c in [starts[0], *route]]
        cells, points = drawn(1)
        assert cells == to_beside and shelf not in cells
        assert page.locator("#map polyline.route[data-robot='1']").count() == (1 if to_beside else 0)
        assert page.locator("#map polyline.route[data-robot='2']").count() == 0
        assert page.locator("#map .routes line").count() == 0  # no straight line to a destination, ever

        # A tick moves robot 0 one cell along its route, with the rest of it; an empty route draws nothing.
        robots = [dict(r, route=r.get("route", [])) for r in detail["robots"]]
        robots[0] = dict(robots[0], cell=list(route[0]), route=[list(c) for c in route[1:]])
        robots[1] = dict(robots[1], route=[])
        sockets[0].send(json.dumps({"type": "tick", "fleet_id": fleet["id"], "tick": detail["tick"] + 1, "robots": robots,
                                    "humans": detail["humans"], "tasks": [], "collisions": 0}))
        page.wait_for_function("t => Number(document.querySelector('#map').dataset.tick) === t", arg=detail["tick"] + 1)
        cells, points = drawn(0)
        assert cells == route[1:]
        assert points[0] == (route[0][1] * 32 + 16.0, route[0][0] * 32 + 16.0)
        assert page.locator("#map polyline.route[data-robot='1']").count() == 0

        # The colours are warehouse.palette's, the ones `warehouse render` draws with.
        style = "([sel, prop]) => getComputedStyle(document.querySelector(sel))[prop]"
        cells_palette = palette.CELLS
        assert page.evaluate(style, ["#map .shelf", "fill"]) == _rgb_css(cells_palette["shelf"])
        assert page.evaluate(style, ["#map .desk rect", "fill"]) == _rgb_css(cells_palette["desk"])
        assert page.evaluate(style, ["#map .desk rect", "stroke"]) == _rgb_css(cells_palette["desk_edge"])
        assert page.evaluate(style, ["#map .goal rect", "fill"]) == _rgb_css(cells_palette["goal"])
        assert page.evaluate(style, ["#map .goal rect", "stroke"]) == _rgb_css(cells_palette["goal_edge"])
        assert page.evaluate(style, ["#map .human .body", "fill"]) == _rgb_css(cells_palette["human"])
        disc = page.get_attribute("#map g.robot[data-index='0'] .disc", "fill")
        assert disc == palette.STATUSES["delivering"]
        assert page.get_attribute("#map polyline.route[data-robot='0']", "stroke") == palette.STATUSES["delivering"]
        assert view.outside == [] and view.errors == [], (view.outside, view.errors)
    finally:
        view.close()


def test_robots_near_a_human_get_their_class_and_the_route_figures_show(browser, start_server) -> None:
    """A tick (stream mocked) flags robot 0 near a human: its disc gets the class "near-human", the others do
    not; the routes panel shows the fleet's figures from GET /fleets/{id}."""
    server = start_server()
    fleet = _baseline_fleet(server, robots=3, humans=1, rate=10.0)
    deadline = time.monotonic() + 30
    while (detail := httpx.get(f"{server.url}/fleets/{fleet['id']}").json())["route"] is None:  # the fleet loading
        assert time.monotonic() < deadline, "the fleet never showed its route figures"
        time.sleep(0.1)
    assert detail["route"]["min_dist"] == 3.0
    sockets: list = []  # type: ignore[type-arg]
    view = Page(browser, server.url)
    page = view.page
    try:
        page.route_web_socket("**/fleets/*/stream?*", lambda ws: sockets.append(ws))
        page.goto(f"{server.url}/")
        page.wait_for_selector("#connection[data-state=live]")
        sockets[0].send(json.dumps({"type": "snapshot", "fleet": detail, "last_event": None}))
        page.wait_for_selector("#map g.robot[data-index='2']")
        robots = [dict(r, route=[], near_human=r["index"] == 0) for r in detail["robots"]]
        tick = detail["tick"] + 1_000_000  # later than any tick the running fleet reaches meanwhile
        sockets[0].send(json.dumps({"type": "tick", "fleet_id": fleet["id"], "tick": tick, "robots": robots,
                                    "humans": detail["humans"], "tasks": [], "collisions": 0}))
        page.wait_for_function("t => Number(document.querySelector('#map').dataset.tick) === t", arg=tick)
        assert page.locator("#map g.robot.near-human").count() == 1
        assert page.get_attribute("#map g.robot[data-index='0']", "data-near-human") == "true"
        assert page.get_attribute("#map g.robot[data-index='1']", "data-near-human") == "false"
        style = "([sel, prop]) => getComputedStyle(document.querySelector(sel))[prop]"
        assert page.evaluate(style, ["#map g.robot[data-index='0'] .disc", "stroke"]) != \
            page.evaluate(style, ["#map g.robot[data-index='1'] .disc", "stroke"])
        page.wait_for_function("() => document.querySelector('#r-since').textContent.includes('ticks')")
        assert page.text_content("#r-near-label") == "robot-ticks within 3 of a human"
        assert page.text_content("#r-near-ticks") != "–"
        assert view.outside == [] and view.errors == [], (view.outside, view.errors)
    finally:
        view.close()


def test_empty_page_hint_works_on_a_fresh_database(browser, start_server) -> None:
    """The page of a service with no fleet shows commands; run as they are, with curl, they start one."""
    server = start_server()
    view = Page(browser, server.url)
    page = view.page
    try:
        page.goto(f"{server.url}/")
        page.wait_for_selector("#no-fleet:not([hidden]) #hint-steps code[data-command]")
        commands = page.eval_on_selector_all("#hint-steps code[data-command]", "els => els.map(e => e.textContent)")
        assert len(commands) == 2, commands  # store a layout, then start a fleet on it
        for command in commands:
            assert command.startswith(f"curl -sS -X POST {server.url}/"), command
            done = subprocess.run(
                ["bash", "-c", command + " -o /dev/null -w '%{http_code}'"],
                capture_output=True, text=True, timeout=60, check=False,
            )
            assert done.returncode == 0, (command, done.stderr)
            assert done.stdout.startswith("2"), (command, done.stdout)
        # The page picks the new fleet up by itself.
        page.wait_for_selector("#no-fleet[hidden]", state="attached", timeout=TIMEOUT_MS)
        page.wait_for_selector("#map g.robot")
        fleets = httpx.get(f"{server.url}/fleets").json()
        assert len(fleets) == 1 and fleets[0]["planner"] == "baseline"
        assert view.errors == [], view.errors
    finally:
        view.close()


# ---------------------------------------------------------------- the dashboard at 1,000 robots
# Robots painted on a canvas, each tick's frame within 16 ms (performance.now() around the page's render),
# zoom and pan, a click on a robot shows its task and route, the task table pages, and a robot near a
# human is painted in its own colour.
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


def test_a_thousand_robots_are_painted_within_the_frame_budget(browser, start_server) -> None:
    server = start_server()
    with httpx.Client(base_url=server.url, timeout=120) as api:
        layout = api.post("/layouts", json={"text": _layout_text(), "name": "thousand"})
        assert layout.status_code == 201, layout.text
        fleet = api.post("/fleets", json={"planner": "pibt", "layout_id": layout.json()["id"], "robots": ROBOTS, "humans": 0,
                                           "tick_rate_hz": 1})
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
        page.wait_for_function(f"() => window.dashboard.state.tick >= {tick0 + 6}", timeout=180_000)
        frames = page.evaluate(f"() => window.dashboard.state.frameMs.slice({start})")
        assert len(frames) >= 6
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
        colour = page.evaluate("""() => {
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
            return {hex, want: d.NEAR_HUMAN};
        }""")
        assert colour["hex"] == colour["want"], colour
        assert view.outside == [] and view.errors == [], (view.outside, view.errors)
    finally:
        view.close()


def test_the_delta_stream_and_a_robot_near_a_human_in_the_svg_map(browser, start_server) -> None:
    """(Stream mocked.) A full tick, then deltas applied field by field; a delta that does not follow the last
    `seq` is ignored; a robot whose entry says near_human is drawn in its own colour."""
    server = start_server()
    fleet = _baseline_fleet(server, robots=2, humans=1, rate=10.0)
    assert httpx.post(f"{server.url}/fleets/{fleet['id']}/stop").status_code == 200
    detail = httpx.get(f"{server.url}/fleets/{fleet['id']}").json()
    tick = detail["tick"]
    sockets: list = []  # type: ignore[type-arg]
    view = Page(browser, server.url)
    page = view.page

    def wait_tick(t: int) -> None:
        page.wait_for_function("t => Number(document.querySelector('#map').dataset.tick) === t", arg=t)

    try:
        page.route_web_socket("**/fleets/*/stream?*", lambda ws: sockets.append(ws))
        page.goto(f"{server.url}/")
        page.wait_for_selector("#connection[data-state=live]")
        sockets[0].send(json.dumps({"type": "snapshot", "fleet": detail, "last_event": None}))
        robots = [{"id": r["id"], "index": r["index"], "cell": r["cell"], "status": r["status"], "task_id": None, "route": [],
                   "near_human": r["index"] == 1} for r in detail["robots"]]
        base = {"type": "tick", "fleet_id": fleet["id"], "humans": detail["humans"], "tasks": [], "collisions": 0}
        sockets[0].send(json.dumps({**base, "seq": 1, "full": True, "tick": tick + 1, "robots": robots}))
        wait_tick(tick + 1)
        near = page.evaluate("() => window.dashboard.NEAR_HUMAN")
        assert page.get_attribute("#map g.robot[data-index='1'] .disc", "fill") == near
        assert page.get_attribute("#map g.robot[data-index='0'] .disc", "fill") != near
        # A delta: only robot 1, only the field that changed.
        sockets[0].send(json.dumps({**base, "seq": 2, "full": False, "tick": tick + 2, "robots": [{"index": 1, "near_human": False}]}))
        wait_tick(tick + 2)
        assert page.locator("#map g.robot.near-human").count() == 0
        cell = [robots[0]["cell"][0], robots[0]["cell"][1]]
        # A delta after a gap in seq is not applied; the next full message is.
        sockets[0].send(json.dumps({**base, "seq": 5, "full": False, "tick": tick + 3, "robots": [{"index": 0, "near_human": True}]}))
        sockets[0].send(json.dumps({**base, "seq": 6, "full": True, "tick": tick + 4, "robots": robots}))
        wait_tick(tick + 4)
        assert page.evaluate("() => window.dashboard.state.robots[0].near_human") is False
        assert page.get_attribute("#map g.robot[data-index='1'] .disc", "fill") == near
        assert [page.get_attribute("#map g.robot[data-index='0']", "data-row"), page.get_attribute("#map g.robot[data-index='0']", "data-col")] \
            == [str(cell[0]), str(cell[1])]
        assert view.outside == [] and view.errors == [], (view.outside, view.errors)
    finally:
        view.close()
