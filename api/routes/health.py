"""GET /healthz: the process is up and its database answers."""

from fastapi import APIRouter

from api.deps import SessionDep
from api.errors import error_responses
from api.schemas import Health
from api.services import health as service

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, responses=error_responses(408, 413, 429, 503))
def healthz(session: SessionDep) -> Health:
    return Health(database=service.database_dialect(session), version="0.1.0")
