"""/tasks: delivery requests, their history, and cancellation."""

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, Header, Query, Response, status

from api.deps import ApiKeyDep, SessionDep, StateDep
from api.schemas import TaskCreate, TaskDetail, TaskOut, TaskPage
from api.services import tasks as service

router = APIRouter(prefix="/tasks", tags=["tasks"], dependencies=[ApiKeyDep])


@router.post("", response_model=TaskOut, status_code=status.HTTP_201_CREATED)
def create_task(
    body: TaskCreate,
    state: StateDep,
    response: Response,
    idempotency_key: Annotated[str | None, Header(alias="Idempotency-Key")] = None,
) -> TaskOut:
    """Queue a delivery from `desk` to `goal`. Stored before the answer; a repeated Idempotency-Key returns the first task (200)."""
    task, created = service.create_task(state.db, body, state.settings, idempotency_key)
    if created:
        state.fleets.notify(task.fleet_id)
    else:
        response.status_code = status.HTTP_200_OK
    return task


@router.get("", response_model=TaskPage)
def list_tasks(
    session: SessionDep,
    status_: Annotated[list[str] | None, Query(alias="status", description="One or more statuses (repeat, or comma-separated)")] = None,
    fleet_id: int | None = None,
    robot_id: int | None = None,
    created_after: datetime | None = None,
    created_before: datetime | None = None,
    cursor: str | None = None,
    limit: Annotated[int, Query(ge=1, le=service.MAX_PAGE)] = 50,
) -> TaskPage:
    return service.list_tasks(
        session, status=status_, fleet_id=fleet_id, robot_id=robot_id, created_after=created_after,
        created_before=created_before, cursor=cursor, limit=limit,
    )


@router.get("/{task_id}", response_model=TaskDetail)
def get_task(task_id: int, state: StateDep) -> TaskDetail:
    with state.db.session(read_only=True) as session:
        return service.task_detail(session, task_id)


@router.post("/{task_id}/cancel", response_model=TaskOut)
def cancel_task(task_id: int, session: SessionDep) -> TaskOut:
    return TaskOut.model_validate(service.cancel_task(session, task_id))
