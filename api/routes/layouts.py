"""/layouts: warehouse grids in the ASCII format."""

from fastapi import APIRouter, Response, status

from api.deps import ApiKeyDep, SessionDep, StateDep
from api.schemas import LayoutCreate, LayoutDetail, LayoutOut
from api.services import layouts as service

router = APIRouter(prefix="/layouts", tags=["layouts"], dependencies=[ApiKeyDep])


@router.post("", response_model=LayoutDetail, status_code=status.HTTP_201_CREATED)
def create_layout(body: LayoutCreate, session: SessionDep, state: StateDep, response: Response) -> LayoutDetail:
    """Store a layout (the same text twice gives the same layout, 200). Errors name line and column."""
    row, created = service.create_layout(session, body.text, body.name, state.settings.max_layout_cells)
    if not created:
        response.status_code = status.HTTP_200_OK
    return LayoutDetail.model_validate(row)


@router.get("", response_model=list[LayoutOut])
def list_layouts(session: SessionDep) -> list[LayoutOut]:
    return [LayoutOut.model_validate(r) for r in service.list_layouts(session)]


@router.get("/{layout_id}", response_model=LayoutDetail)
def get_layout(layout_id: int, session: SessionDep) -> LayoutDetail:
    return LayoutDetail.model_validate(service.get_layout(session, layout_id))
