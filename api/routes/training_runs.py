"""/training-runs: train a curriculum in a worker process and store the result as a policy."""

from fastapi import APIRouter, status

from api.deps import ApiKeyDep, SessionDep, StateDep
from api.schemas import TrainingRunCreate, TrainingRunOut
from api.services import training as service

router = APIRouter(prefix="/training-runs", tags=["training"], dependencies=[ApiKeyDep])


@router.post("", response_model=TrainingRunOut, status_code=status.HTTP_202_ACCEPTED)
def create_run(body: TrainingRunCreate, session: SessionDep, state: StateDep) -> TrainingRunOut:
    run = service.create_run(session, body, state.settings, state.owner)
    state.training.submit(run.id)
    return TrainingRunOut.model_validate(run)


@router.get("", response_model=list[TrainingRunOut])
def list_runs(session: SessionDep) -> list[TrainingRunOut]:
    return [TrainingRunOut.model_validate(r) for r in service.list_runs(session)]


@router.get("/{run_id}", response_model=TrainingRunOut)
def get_run(run_id: int, session: SessionDep) -> TrainingRunOut:
    return TrainingRunOut.model_validate(service.get_run(session, run_id))


@router.post("/{run_id}/cancel", response_model=TrainingRunOut)
def cancel_run(run_id: int, session: SessionDep) -> TrainingRunOut:
    return TrainingRunOut.model_validate(service.cancel_run(session, run_id))
