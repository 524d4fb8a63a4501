"""/tasks: delivery requests, their history, and cancellation."""

from typing import Annotated

from fastapi import APIRouter, Header, Query, Response, status
from pydantic import Field, WithJsonSchema
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.deps import ApiKeyDep, PathId, SessionDep, StateDep
from api.errors import error_responses
from api.schemas import (
    MAX_ID,
    DateTimeText,
    TaskBatchCreate,
    TaskBatchOut,
    TaskBatchRefused,
    TaskCreate,
    TaskDetail,
    TaskOut,
    TaskPage,
)
from api.services import tasks as service
from warehouse.fleet import TASK_STATUSES

router = APIRouter(prefix="/tasks", tags=["tasks"], dependencies=[ApiKeyDep])

_TASK_LINKS = {
    "GetTask": {"operationId": "get_task", "parameters": {"task_id": "$response.body#/id"}, "description": "The task and its history."},
    "CancelTask": {"operationId": "cancel_task", "parameters": {"task_id": "$response.body#/id"}, "description": "Cancel the task."},
}
_ONE_STATUS = "|".join(TASK_STATUSES)
STATUS_PATTERN = f"^(?:{_ONE_STATUS}|)(?:,(?:{_ONE_STATUS}|))*$"
# The pattern is stated in the document; the service checks it and names the unknown status.
CURSOR_PATTERN = r"^[A-Za-z0-9_=-]*$"
"""A cursor is URL-safe base64 (api.services.tasks.encode_cursor); which ones the service issued, no schema can say."""
StatusList = Annotated[str, Field(max_length=200), WithJsonSchema({"type": "string", "pattern": STATUS_PATTERN, "maxLength": 200})]


@router.post(
    "", response_model=TaskOut, status_code=status.HTTP_201_CREATED,
    responses={
        201: {"description": "Stored and queued", "links": _TASK_LINKS},
        200: {"model": TaskOut, "description": "The task a repeated Idempotency-Key names", "links": _TASK_LINKS},
        **error_responses(400, 404, 409, 422),
    },
)
async def create_task(
    body: TaskCreate,
    state: StateDep,
    response: Response,
    idempotency_key: Annotated[
        str | None, Header(alias="Idempotency-Key", min_length=1, max_length=200, description="Retries with the same key and body return the first task.")
    ] = None,
) -> TaskOut:
    """Queue a delivery from `desk` to `goal`. Stored before the answer; a repeated Idempotency-Key returns the first task (200)."""
    # async: the task is stored by the intake's writer thread (with the tasks that arrive meanwhile); this only waits.
    task, created = await state.intake.create(body, idempotency_key)
    if created:
        state.fleets.notify(task.fleet_id)
    else:
        response.status_code = status.HTTP_200_OK
    return task


@router.post(
    "/batch", response_model=TaskBatchOut, status_code=status.HTTP_201_CREATED,
    responses={
        201: {"description": "Every task stored (some may be replays of earlier requests, `created: false`)"},
        200: {"model": TaskBatchOut, "description": "Every item repeated an earlier request's idempotency_key: nothing new was stored"},
        **error_responses(400),
        422: {"model": TaskBatchRefused, "description": "Bad items (each named by index and field, with the status POST /tasks would "
                                                         "answer for it alone), or a malformed body; nothing was stored"},
    },
)
def create_tasks(body: TaskBatchCreate, state: StateDep) -> Response:
    """Queue 1 to 1,000 deliveries in one transaction: all are stored, or none.

    Each item is what POST /tasks takes, plus its own optional `idempotency_key` (the header of POST /tasks
    as a field): an item whose key an earlier request used with the same body answers that task
    (`created: false`); with another body the batch is refused. Any bad item refuses the whole batch
    (422) with one error per bad item.
    """
    items: list[tuple[TaskCreate, str | None]] = [(t, t.idempotency_key) for t in body.tasks]  # an item is a TaskCreate with its key
    stored = service.store_batch(state.db, items, state.settings)
    for fleet_id in sorted({task.fleet_id for task, created in stored if created}):
        state.fleets.notify(fleet_id)
    # The answer's JSON built from plain values (`service.batch_answer_json`) rather than a model per task.
    return Response(service.batch_answer_json(stored), media_type="application/json",
                    status_code=status.HTTP_201_CREATED if any(created for _, created in stored) else status.HTTP_200_OK)


@router.api_route("/batch", methods=["GET", "PUT", "PATCH", "DELETE"], include_in_schema=False)
def tasks_batch_other_methods() -> None:
    """Only POST: without this, GET /tasks/batch would reach GET /tasks/{task_id} and answer 422 instead of 405."""
    raise StarletteHTTPException(status_code=status.HTTP_405_METHOD_NOT_ALLOWED)


@router.get("", response_model=TaskPage, responses=error_responses(422))
def list_tasks(
    session: SessionDep,
    status_: Annotated[
        list[StatusList] | None,
        Query(alias="status", max_length=20, description=f"One or more of {', '.join(TASK_STATUSES)} (repeat, or comma-separated)"),
    ] = None,
    fleet_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    robot_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    created_after: Annotated[DateTimeText | None, Query(description="ISO 8601 with a timezone")] = None,
    created_before: Annotated[DateTimeText | None, Query(description="ISO 8601 with a timezone")] = None,
    cursor: Annotated[
        str | None, Query(max_length=200, pattern=CURSOR_PATTERN, description="A `next_cursor` of an earlier page; empty or omitted: the first page.")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=service.MAX_PAGE)] = 50,
) -> TaskPage:
    return service.list_tasks(
        session, status=status_, fleet_id=fleet_id, robot_id=robot_id, created_after=created_after,
        created_before=created_before, cursor=cursor, limit=limit,
    )


@router.get("/{task_id}", response_model=TaskDetail, responses=error_responses(404, 422))
async def get_task(task_id: PathId, state: StateDep) -> TaskDetail:
    # async: read by the intake's reader thread (with the reads that arrive meanwhile); this only waits.
    return await state.intake.detail(task_id)


@router.post("/{task_id}/cancel", response_model=TaskOut, responses=error_responses(404, 409, 422))
def cancel_task(task_id: PathId, session: SessionDep) -> TaskOut:
    """Cancel a task that has not finished (again: harmless, 200); a finished task is 409."""
    return TaskOut.model_validate(service.cancel_task(session, task_id))
