"""GET /healthz: the process is up and its database answers."""

from fastapi import APIRouter
from sqlalchemy import text

from api.deps import SessionDep, StateDep
from api.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
def healthz(session: SessionDep, state: StateDep) -> Health:
    session.execute(text("SELECT 1"))
    return Health(database=state.db.engine.dialect.name, version="0.1.0")
