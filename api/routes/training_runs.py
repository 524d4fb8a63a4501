"""/training-runs: train a curriculum in a worker process and store the result as a policy."""

from fastapi import APIRouter, status

from api.deps import ApiKeyDep, PathId, SessionDep, StateDep
from api.errors import error_responses
from api.schemas import TrainingRunCreate, TrainingRunOut
from api.services import training as service

router = APIRouter(prefix="/training-runs", tags=["training"], dependencies=[ApiKeyDep])

_RUN_LINKS = {
    "GetRun": {"operationId": "get_run", "parameters": {"run_id": "$response.body#/id"}},
    "CancelRun": {"operationId": "cancel_run", "parameters": {"run_id": "$response.body#/id"}},
}


@router.post(
    "", response_model=TrainingRunOut, status_code=status.HTTP_202_ACCEPTED,
    responses={202: {"description": "Queued", "links": _RUN_LINKS}, **error_responses(400, 404, 422, 429)},
)
def create_run(body: TrainingRunCreate, session: SessionDep, state: StateDep) -> TrainingRunOut:
    """Queue a training run (429 while WAREHOUSE_MAX_QUEUED_TRAINING_RUNS runs are queued or running)."""
    run = service.create_run(session, body, state.settings, state.owner)
    state.training.submit(run.id)
    return TrainingRunOut.model_validate(run)


@router.get("", response_model=list[TrainingRunOut])
def list_runs(session: SessionDep) -> list[TrainingRunOut]:
    return [TrainingRunOut.model_validate(r) for r in service.list_runs(session)]


@router.get("/{run_id}", response_model=TrainingRunOut, responses=error_responses(404, 422))
def get_run(run_id: PathId, session: SessionDep) -> TrainingRunOut:
    return TrainingRunOut.model_validate(service.get_run(session, run_id))


@router.post("/{run_id}/cancel", response_model=TrainingRunOut, responses=error_responses(404, 409, 422))
def cancel_run(run_id: PathId, session: SessionDep) -> TrainingRunOut:
    return TrainingRunOut.model_validate(service.cancel_run(session, run_id))
