"""The dashboard in a real browser: Debian's headless Chromium driven by Playwright, against uvicorn.

The browser is the system's /usr/bin/chromium (`make test` installs it with
scripts/ensure_chromium.sh); Playwright never downloads one. Every request the
page makes to another host is refused and recorded: the page must need none.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

from warehouse.layout import default_layout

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
    fleet = _baseline_fleet(server, robots=2, humans=2, rate=10.0)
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
        first = _create_task_through_form(page, desk=0, goal=1)
        page.wait_for_selector(f"#tasks-body tr[data-task-id='{first}']")
        second = _create_task_through_form(page, desk=1, goal=2, priority=1)
        page.click(f"#tasks-body tr[data-task-id='{second}'] button[data-cancel]")
        page.wait_for_selector(f"#tasks-body tr[data-task-id='{second}'][data-status='cancelled']")
        before = _robots_drawn(page)
        page.wait_for_function(
            "before => JSON.stringify([...document.querySelectorAll('#map g.robot')]"
            ".map(e => [e.dataset.index, e.dataset.row, e.dataset.col])) !== JSON.stringify(before)",
            arg=[list(r) for r in before],
        )
        assert _robots_drawn(page) != before
        state_cells = page.evaluate("window.dashboard.state.robots.map(r => r.cell)")
        assert sorted(tuple(c) for c in state_cells) == sorted((int(r), int(c)) for _, r, c in _robots_drawn(page))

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
    # The stream was opened with the key as a subprotocol: no key in its URL, and none anywhere in the log.
    assert 'WebSocket /fleets/1/stream" [accepted]' in log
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
