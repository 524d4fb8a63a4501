"""/policies: policy files made by `warehouse train`, validated on upload, returned byte for byte."""

from typing import Annotated

from fastapi import APIRouter, File, Form, Response, UploadFile, status

from api.deps import ApiKeyDep, PathId, SessionDep, StateDep
from api.errors import error_responses
from api.schemas import MAX_ID, NAME_LENGTH, NO_NUL, PolicyDetail, PolicyOut
from api.services import policies as service

router = APIRouter(prefix="/policies", tags=["policies"], dependencies=[ApiKeyDep])

_POLICY_LINKS = {
    "GetPolicy": {"operationId": "get_policy", "parameters": {"policy_id": "$response.body#/id"}},
    "GetPolicyFile": {"operationId": "get_policy_file", "parameters": {"policy_id": "$response.body#/id"}},
    "CreateFleet": {"operationId": "create_fleet", "requestBody": {"policy_id": "$response.body#/id"}},
}


@router.post(
    "", response_model=PolicyDetail, status_code=status.HTTP_201_CREATED,
    responses={
        201: {"description": "Stored", "links": _POLICY_LINKS},
        200: {"model": PolicyDetail, "description": "The same bytes were stored before: that policy", "links": _POLICY_LINKS},
        **error_responses(400, 404, 422),
    },
)
def upload_policy(
    file: Annotated[UploadFile, File(description="The .npz policy file (at most WAREHOUSE_MAX_UPLOAD_BYTES)")],
    session: SessionDep,
    state: StateDep,
    response: Response,
    name: Annotated[str | None, Form(max_length=NAME_LENGTH, pattern=NO_NUL, description="Empty or omitted: '<strategy>-seed<seed>'")] = None,
    layout_id: Annotated[int | None, Form(ge=1, le=MAX_ID, description="Check the policy was trained on this stored layout")] = None,
) -> PolicyDetail:
    """Upload a policy (multipart field `file`); 422 naming the field at fault, and nothing stored, if it is not usable."""
    # A plain def: reading the spooled upload, unzipping and hashing it run in a worker thread, never on the event loop.
    data = service.read_upload(file.file, state.settings.max_upload_bytes)
    row, created = service.upload_policy(session, data, name, layout_id, state.settings)
    if not created:
        response.status_code = status.HTTP_200_OK
    return PolicyDetail.model_validate(row)


@router.get("", response_model=list[PolicyOut])
def list_policies(session: SessionDep) -> list[PolicyOut]:
    return [PolicyOut.model_validate(r) for r in service.list_policies(session)]


@router.get("/{policy_id}", response_model=PolicyDetail, responses=error_responses(404, 422))
def get_policy(policy_id: PathId, session: SessionDep) -> PolicyDetail:
    return PolicyDetail.model_validate(service.get_policy(session, policy_id))


@router.get(
    "/{policy_id}/file", response_class=Response,
    responses={
        200: {"content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
              "description": "The file exactly as uploaded",
              "headers": {"X-Policy-Sha256": {"schema": {"type": "string"}, "description": "sha256 of the file"}}},
        **error_responses(404, 422),
    },
)
def get_policy_file(policy_id: PathId, session: SessionDep) -> Response:
    row, data = service.policy_file(session, policy_id)
    return Response(
        content=data, media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="policy-{row.id}.npz"', "X-Policy-Sha256": row.sha256},
    )
