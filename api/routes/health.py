"""GET /healthz: the process is up and its database answers."""

from fastapi import APIRouter

from api.deps import SessionDep
from api.schemas import Health
from api.services import health as service

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
def healthz(session: SessionDep) -> Health:
    return Health(database=service.database_dialect(session), version="0.1.0")
