"""/layouts: warehouse grids in the ASCII format."""

from fastapi import APIRouter, Response, status

from api.deps import ApiKeyDep, PathId, SessionDep, StateDep
from api.errors import error_responses
from api.schemas import LayoutCreate, LayoutDetail, LayoutOut
from api.services import layouts as service

router = APIRouter(prefix="/layouts", tags=["layouts"], dependencies=[ApiKeyDep])

_LAYOUT_LINKS = {
    "GetLayout": {"operationId": "get_layout", "parameters": {"layout_id": "$response.body#/id"}},
    "CreateBaselineFleet": {
        "operationId": "create_fleet", "requestBody": {"planner": "baseline", "layout_id": "$response.body#/id"},
        "description": "A fleet on this layout, driven by the baseline planner.",
    },
}


@router.post(
    "", response_model=LayoutDetail, status_code=status.HTTP_201_CREATED,
    responses={
        201: {"description": "Stored", "links": _LAYOUT_LINKS},
        200: {"model": LayoutDetail, "description": "The same text was stored before: that layout", "links": _LAYOUT_LINKS},
        **error_responses(400, 422),
    },
)
def create_layout(body: LayoutCreate, session: SessionDep, state: StateDep, response: Response) -> LayoutDetail:
    """Store a layout (the same text twice gives the same layout, 200). Errors name line and column."""
    row, created = service.create_layout(session, body.text, body.name, state.settings.max_layout_cells)
    if not created:
        response.status_code = status.HTTP_200_OK
    return LayoutDetail.model_validate(row)


@router.get("", response_model=list[LayoutOut])
def list_layouts(session: SessionDep) -> list[LayoutOut]:
    return [LayoutOut.model_validate(r) for r in service.list_layouts(session)]


@router.get("/{layout_id}", response_model=LayoutDetail, responses=error_responses(404, 422))
def get_layout(layout_id: PathId, session: SessionDep) -> LayoutDetail:
    return LayoutDetail.model_validate(service.get_layout(session, layout_id))
