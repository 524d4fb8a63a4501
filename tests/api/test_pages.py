"""The dashboard and docs pages: served from the package, every asset they name is there, nothing from elsewhere."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.routes.pages import STATIC_DIR
from api.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
IMPORT = re.compile(r"""^import\s[^;]*?from\s+["'](\./[^"']+)["']""", re.M)
ASSET = re.compile(r"""(?:src|href)="(static/[^"]+)\"""")


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    db = tmp_path_factory.mktemp("pages") / "pages.db"
    with TestClient(create_app(Settings(database_url=f"sqlite:///{db}", environment="test"))) as c:
        yield c


def _module_graph() -> set[str]:
    """Every file index.html names, and every module those import, as paths under static/."""
    html = (STATIC_DIR / "index.html").read_text()
    seen: set[str] = set()
    todo = [m.removeprefix("static/") for m in ASSET.findall(html)]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        if name.endswith(".js"):
            todo += [m.removeprefix("./") for m in IMPORT.findall((STATIC_DIR / name).read_text())]
    return seen


@pytest.mark.parametrize("path", ["/", "/dashboard"])
def test_the_dashboard_page_is_served_with_a_strict_content_policy(pages, path: str) -> None:
    r = pages.get(path)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "default-src 'self'" in r.headers["content-security-policy"]
    assert 'src="static/dashboard.js"' in r.text and 'type="module"' in r.text


def test_every_file_the_page_loads_is_served_with_its_type(pages) -> None:
    files = _module_graph()
    assert {"dashboard.js", "api.js", "map.js", "view.js", "style.css", "favicon.svg"} <= files
    types = {".js": "text/javascript", ".css": "text/css", ".svg": "image/svg+xml"}
    for name in files:
        r = pages.get(f"/static/{name}")
        assert r.status_code == 200, name
        assert r.headers["content-type"].split(";")[0] == types[Path(name).suffix], name  # ES modules need a JS type
        text = r.text.replace('"http://www.w3.org/2000/svg"', "")  # the SVG namespace is a name, never fetched
        assert "http://" not in text and "https://" not in text, f"{name} names an outside URL"


def test_docs_pages_use_the_vendored_viewers(pages) -> None:
    for path, assets in {
        "/docs": ["vendor/swagger-ui/swagger-ui-bundle.js", "vendor/swagger-ui/swagger-ui.css"],
        "/redoc": ["vendor/redoc/redoc.standalone.js"],
    }.items():
        r = pages.get(path)
        assert r.status_code == 200 and "img-src 'self'" in r.headers["content-security-policy"]
        urls = re.findall(r"""(?:src|href)=["']([^"']+)["']""", r.text)
        assert all(u.startswith("/static/") for u in urls), urls
        for asset in assets:
            assert f"/static/{asset}" in urls
            assert pages.get(f"/static/{asset}").status_code == 200
    assert "validatorUrl" in pages.get("/docs").text  # no validator badge from an outside server
    assert pages.get("/docs/oauth2-redirect").status_code == 200
    for folder, licences in {"swagger-ui": ["LICENSE", "NOTICE"], "redoc": ["LICENSE"]}.items():
        for name in licences:
            assert "Copyright" in (STATIC_DIR / "vendor" / folder / name).read_text(), (folder, name)


def test_no_path_outside_the_static_folder_is_served(pages) -> None:
    for path in ("/static/../app.py", "/static/%2e%2e/app.py", "/static/vendor/../../settings.py", "/static/nope.js"):
        assert pages.get(path).status_code == 404, path


def test_the_openapi_description_documents_the_stream(pages) -> None:
    spec = pages.get("/openapi.json").json()
    description = spec["info"]["description"]
    for words in ("WS /fleets/{fleet_id}/stream", '"type": "snapshot"', '"type": "tick"', "4404", "1008", "api_key"):
        assert words in description, words
    assert "/metrics" in spec["paths"]
    assert "/" not in spec["paths"] and "/docs" not in spec["paths"]


def test_the_wheel_ships_the_dashboard_and_the_docs_viewers(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True, capture_output=True,
    )
    with zipfile.ZipFile(next(tmp_path.glob("*.whl"))) as zf:
        names = set(zf.namelist())
    wanted = {f"api/static/{n}" for n in _module_graph() | {"index.html"}}
    wanted |= {f"api/static/vendor/{p.relative_to(STATIC_DIR / 'vendor')}" for p in (STATIC_DIR / "vendor").rglob("*") if p.is_file()}
    assert wanted <= names, sorted(wanted - names)


def test_the_dashboard_describes_every_planner_a_fleet_can_run(pages) -> None:
    from warehouse.fleet import PLANNERS

    script = pages.get("/static/dashboard.js").text
    titles = script[script.index('$("planner").title = {'):]
    titles = titles[:titles.index("}[f.planner]")]
    named = set(re.findall(r"^\s+(\w+): \"", titles, re.M))
    assert named == set(PLANNERS)  # a fleet's planner pill has a hover text for each, none for planners it cannot run
