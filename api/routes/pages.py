"""The pages a browser opens: the live dashboard (`/`, `/dashboard`) and the API docs (`/docs`, `/redoc`).

Everything they load comes from `api/static/` in the package (the docs viewers
are vendored in `api/static/vendor/`), so they work without a network. The
pages hold no data, so they need no API key; the dashboard asks for one when
the API answers 401.
"""

from importlib import resources
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import FileResponse, HTMLResponse

router = APIRouter(include_in_schema=False)

STATIC_DIR = Path(str(resources.files("api").joinpath("static")))
# Swagger UI would otherwise offer a validator badge fetched from an outside server.
SWAGGER_PARAMETERS = {"validatorUrl": None, "tryItOutEnabled": True}
# The dashboard loads nothing but its own files and talks only to this service.
DASHBOARD_CSP = (
    "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; connect-src 'self'; "
    "object-src 'none'; base-uri 'self'; frame-ancestors 'self'"
)
# The docs viewers inline their start-up script and styles; images are the one thing they would
# fetch from elsewhere (ReDoc's sidebar logo), and the browser refuses that here.
DOCS_CSP = "img-src 'self' data:; object-src 'none'; base-uri 'self'; frame-ancestors 'self'"


def _static(request: Request, path: str) -> str:
    return f"{request.scope.get('root_path', '')}/static/{path}"


@router.get("/", response_class=FileResponse)
@router.get("/dashboard", response_class=FileResponse)
def dashboard() -> FileResponse:
    """The live map of a fleet, its tasks and counters (plain HTML and ES modules, no build step)."""
    headers = {"Cache-Control": "no-cache", "Content-Security-Policy": DASHBOARD_CSP}
    return FileResponse(STATIC_DIR / "index.html", media_type="text/html", headers=headers)


@router.get("/docs", response_class=HTMLResponse)
def swagger_ui(request: Request) -> HTMLResponse:
    root = request.scope.get("root_path", "")
    page = get_swagger_ui_html(
        openapi_url=f"{root}{request.app.openapi_url}",
        title=f"{request.app.title}: Swagger UI",
        swagger_js_url=_static(request, "vendor/swagger-ui/swagger-ui-bundle.js"),
        swagger_css_url=_static(request, "vendor/swagger-ui/swagger-ui.css"),
        swagger_favicon_url=_static(request, "favicon.svg"),
        oauth2_redirect_url=f"{root}/docs/oauth2-redirect",
        swagger_ui_parameters=SWAGGER_PARAMETERS,
    )
    page.headers["Content-Security-Policy"] = DOCS_CSP
    return page


@router.get("/docs/oauth2-redirect", response_class=HTMLResponse)
def swagger_ui_redirect() -> HTMLResponse:
    return get_swagger_ui_oauth2_redirect_html()


@router.get("/redoc", response_class=HTMLResponse)
def redoc(request: Request) -> HTMLResponse:
    root = request.scope.get("root_path", "")
    page = get_redoc_html(
        openapi_url=f"{root}{request.app.openapi_url}",
        title=f"{request.app.title}: ReDoc",
        redoc_js_url=_static(request, "vendor/redoc/redoc.standalone.js"),
        redoc_favicon_url=_static(request, "favicon.svg"),
        with_google_fonts=False,
    )
    page.headers["Content-Security-Policy"] = DOCS_CSP
    return page
