"""/keys: named API keys with roles (admin only). A key's token is shown once, when it is created."""

from fastapi import APIRouter, Response, status

from api.deps import ApiKeyDep, SessionDep, StateDep
from api.schemas import KeyCreate, KeyCreated, KeyOut
from api.services import keys as service

router = APIRouter(prefix="/keys", tags=["keys"], dependencies=[ApiKeyDep])


@router.post("", response_model=KeyCreated, status_code=status.HTTP_201_CREATED)
def create_key(body: KeyCreate, session: SessionDep, state: StateDep) -> KeyCreated:
    """Create a key; the answer's `token` is the only copy (the database keeps its sha256).

    On an open service (no WAREHOUSE_API_KEY, no key yet) the first key switches authentication on."""
    created = service.create_key(session, body.name, body.role)
    state.keys.invalidate()
    return KeyCreated.model_validate(created)


@router.get("", response_model=list[KeyOut])
def list_keys(session: SessionDep) -> list[KeyOut]:
    return [KeyOut.model_validate(k) for k in service.list_keys(session)]


@router.delete("/{name}", status_code=status.HTTP_204_NO_CONTENT, response_class=Response)
def revoke_key(name: str, session: SessionDep, state: StateDep) -> Response:
    """Revoke a key: its token stops working at once here, within WAREHOUSE_KEYS_REFRESH_SECONDS elsewhere."""
    service.revoke_key(session, name)
    state.keys.invalidate()
    return Response(status_code=status.HTTP_204_NO_CONTENT)
