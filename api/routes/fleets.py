"""/fleets: live simulations, their state, and the per-tick WebSocket stream."""

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Query, Response, WebSocket, WebSocketDisconnect, status
from starlette.concurrency import run_in_threadpool

from api.deps import ApiKeyDep, AppState, PathId, SessionDep, StateDep
from api.errors import NotFound, error_responses
from api.schemas import FleetCreate, FleetDetail, FleetOut
from api.services import fleets as service

router = APIRouter(prefix="/fleets", tags=["fleets"], dependencies=[ApiKeyDep])

_FLEET_LINKS = {
    "GetFleet": {"operationId": "get_fleet", "parameters": {"fleet_id": "$response.body#/id"}},
    "CreateTask": {"operationId": "create_task", "requestBody": {"fleet_id": "$response.body#/id"}, "description": "A delivery for this fleet."},
}


@router.post(
    "", response_model=FleetDetail, status_code=status.HTTP_201_CREATED,
    responses={201: {"description": "Started", "links": _FLEET_LINKS}, **error_responses(400, 404, 422)},
)
def create_fleet(body: FleetCreate, session: SessionDep, state: StateDep) -> FleetDetail:
    """Start a live fleet: robots on the layout's 'R' cells acting on the policy, humans on its 'H' cells."""
    fleet = service.create_fleet(session, body, state.settings, state.owner)
    state.fleets.start(fleet.id)
    return service.fleet_detail(session, fleet.id, state.settings, state.fleets)


def _detail(state: AppState, fleet_id: int) -> FleetDetail:
    with state.db.session(read_only=True) as s:
        return service.fleet_detail(s, fleet_id, state.settings, state.fleets)


@router.post("/{fleet_id}/stop", response_model=FleetDetail, responses=error_responses(404, 422))
def stop_fleet(fleet_id: PathId, state: StateDep) -> FleetDetail:
    """Stop the fleet: it no longer ticks (across restarts too); its tasks in flight go back to the queue
    (those already delivered, `returning`, are completed).

    Queued tasks stay queued, and tasks may still be posted to it; they run when the fleet starts again.
    Stopping a stopped fleet changes nothing.
    """
    service.stop_fleet(state.db, state.fleets, fleet_id)
    return _detail(state, fleet_id)


@router.post("/{fleet_id}/start", response_model=FleetDetail, responses=error_responses(404, 409, 422))
def start_fleet(fleet_id: PathId, state: StateDep) -> FleetDetail:
    """Start a stopped fleet (or one in error) where it stopped; starting a running fleet changes nothing."""
    service.start_fleet(state.db, state.fleets, state.settings, state.owner, fleet_id)
    return _detail(state, fleet_id)


@router.delete("/{fleet_id}", status_code=status.HTTP_204_NO_CONTENT, response_class=Response,
               responses=error_responses(404, 409, 422))
def delete_fleet(fleet_id: PathId, state: StateDep) -> Response:
    """Delete a stopped fleet, its robots, its tasks and their history (409 unless stopped)."""
    service.delete_fleet(state.db, state.fleets, fleet_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("", response_model=list[FleetOut])
def list_fleets(session: SessionDep, state: StateDep) -> list[FleetOut]:
    return service.list_fleets(session, state.settings)


@router.get("/{fleet_id}", response_model=FleetDetail, responses=error_responses(404, 422))
def get_fleet(fleet_id: PathId, session: SessionDep, state: StateDep) -> Response:
    # Serialised here in one call (pydantic-core) rather than validated again as the response model: a fleet
    # of 1,000 robots would otherwise be checked robot by robot on every read.
    detail = service.fleet_detail(session, fleet_id, state.settings, state.fleets)
    return Response(detail.model_dump_json(), media_type="application/json")


def _snapshot(state: AppState, fleet_id: int) -> dict[str, Any]:
    with state.db.session(read_only=True) as s:
        detail = service.fleet_detail(s, fleet_id, state.settings, state.fleets)
        last = service.last_event_id(s, fleet_id)
    return {"type": "snapshot", "fleet": detail.model_dump(mode="json"), "last_event": last}


def _from_db(state: AppState, fleet_id: int, after: int) -> tuple[dict[str, Any], int]:
    with state.db.session(read_only=True) as s:
        return service.stream_message_from_db(s, fleet_id, after)


@router.websocket("/{fleet_id}/stream")
async def stream(
    websocket: WebSocket, fleet_id: PathId,
    deltas: Annotated[bool, Query(description="Send what changed: a full `tick` message, then deltas (default: false, every tick full)")] = False,
) -> None:
    """First a `snapshot` message (the fleet as GET /fleets/{id} shows it), then one `tick` message per tick.

    Each `tick` carries `seq` (one more per message of this process's fleet thread) and `full`. With
    `?deltas=true` only the first `tick` and those after a resync are full; the others carry only the
    robots whose entry changed (their changed fields, `route_drop: k` for a route that advanced k
    cells), `humans` only when they moved, and the task changes. A client that falls behind has its
    waiting messages dropped and gets the newest full message (a jump in `seq`).
    """
    state: AppState = websocket.app.state.warehouse
    await websocket.accept()
    try:
        snap = await run_in_threadpool(_snapshot, state, fleet_id)
    except NotFound as exc:
        await websocket.send_json({"type": "error", "detail": exc.detail, "field": exc.field})
        await websocket.close(code=4404, reason=exc.detail[:120])
        return
    try:
        await websocket.send_json(snap)
        last_event = int(snap["last_event"])
        last_tick = int(snap["fleet"]["tick"])
        while True:
            runtime = state.fleets.get(fleet_id)
            if runtime is not None:
                sub = runtime.subscribe(asyncio.get_running_loop(), deltas=deltas)
                try:
                    while runtime.is_alive():
                        try:
                            message = await asyncio.wait_for(sub.queue.get(), timeout=1.0)
                        except TimeoutError:
                            continue
                        if int(message["tick"]) <= last_tick and not deltas:  # deltas: each message builds on the one before
                            continue
                        last_tick = int(message["tick"])
                        await websocket.send_text(message.text)  # encoded once by the fleet's thread, for every subscriber
                finally:
                    runtime.unsubscribe(sub)
                last_event = await run_in_threadpool(lambda: _last_event(state, fleet_id))
                continue
            # Another process runs this fleet: follow it through the database.
            from_db, newest = await run_in_threadpool(_from_db, state, fleet_id, last_event)
            from_db["full"] = True  # read from the database: every robot, every time
            if int(from_db["tick"]) > last_tick or from_db["tasks"]:
                last_tick, last_event = max(last_tick, int(from_db["tick"])), newest
                await websocket.send_json(from_db)
            await asyncio.sleep(0.05)
    except (WebSocketDisconnect, RuntimeError):
        return


def _last_event(state: AppState, fleet_id: int) -> int:
    with state.db.session(read_only=True) as s:
        return service.last_event_id(s, fleet_id)
