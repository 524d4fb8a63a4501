"""/keys: named API keys with roles (admin only). A key's token is shown once, when it is created."""

from typing import Annotated

from fastapi import APIRouter, Path, Response, status

from api.deps import ApiKeyDep, PrincipalDep, SessionDep, StateDep
from api.errors import Forbidden, error_responses
from api.schemas import KEY_NAME_LENGTH, KEY_NAME_PATTERN, KeyCreate, KeyCreated, KeyOut
from api.services import keys as service

router = APIRouter(prefix="/keys", tags=["keys"], dependencies=[ApiKeyDep])


@router.post("", response_model=KeyCreated, status_code=status.HTTP_201_CREATED,
             responses=error_responses(409, 422))
def create_key(body: KeyCreate, session: SessionDep, state: StateDep, caller: PrincipalDep) -> KeyCreated:
    """Create a key; the answer's `token` is the only copy (the database keeps its sha256).

    An open service (no WAREHOUSE_API_KEY, no key yet) refuses (403): an anonymous request must not be
    able to lock everyone out. Its first key comes from `warehouse keys create` or WAREHOUSE_API_KEY."""
    if caller.open:
        raise Forbidden("the service is open: create its first key with `warehouse keys create` (or set "
                        "WAREHOUSE_API_KEY), then manage keys here with an admin key", field="X-API-Key")
    created = service.create_key(session, body.name, body.role)
    state.keys.invalidate()
    return KeyCreated.model_validate(created)


@router.get("", response_model=list[KeyOut])
def list_keys(session: SessionDep) -> list[KeyOut]:
    return [KeyOut.model_validate(k) for k in service.list_keys(session)]


@router.delete("/{name}", status_code=status.HTTP_204_NO_CONTENT, response_class=Response,
               responses=error_responses(404, 422))
def revoke_key(
    name: Annotated[str, Path(min_length=1, max_length=KEY_NAME_LENGTH, pattern=KEY_NAME_PATTERN, description="The key's name.")],
    session: SessionDep,
    state: StateDep,
) -> Response:
    """Revoke a key: its token stops working at once here, within WAREHOUSE_KEYS_REFRESH_SECONDS elsewhere."""
    service.revoke_key(session, name)
    state.keys.invalidate()
    return Response(status_code=status.HTTP_204_NO_CONTENT)
