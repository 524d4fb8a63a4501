"""GET /metrics: Prometheus text exposition of the app's registry (see api/metrics.py)."""

from fastapi import APIRouter, Request, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from api.deps import ApiKeyDep

router = APIRouter(tags=["metrics"], dependencies=[ApiKeyDep])


@router.get(
    "/metrics",
    response_class=Response,
    responses={
        200: {"content": {"text/plain": {}}, "description": "Prometheus text format 0.0.4"},
    },
)
def metrics(request: Request) -> Response:
    """Requests, tasks by status, queue lengths, fleet tick rate and lag, dispatch latency, deliveries.

    A plain `def`: the task gauges are read from the database while the registry is collected.
    """
    return Response(generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)
