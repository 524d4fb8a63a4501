"""Policies: uploaded .npz files, validated by warehouse.policy before anything is written."""

from __future__ import annotations

import hashlib

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.errors import Invalid, NotFound
from api.models import PolicyRow
from api.services.layouts import get_layout, store_layout
from warehouse.layout import default_layout, parse_layout
from warehouse.policy import Policy, PolicyError, load_policy_bytes

MAX_POLICY_BYTES = 256 * 1024 * 1024


def validate_policy(data: bytes, layout_text: str | None = None) -> Policy:
    if not data:
        raise Invalid("the uploaded file is empty", field="file")
    if len(data) > MAX_POLICY_BYTES:
        raise Invalid(f"the file is larger than {MAX_POLICY_BYTES} bytes", field="file")
    try:
        return load_policy_bytes(data, parse_layout(layout_text) if layout_text is not None else None)
    except PolicyError as exc:
        field = "layout_id" if exc.field == "layout" else exc.field
        raise Invalid(exc.reason, field=field) from None


def store_policy(session: Session, data: bytes, policy: Policy, name: str | None, training_run_id: int | None = None) -> tuple[PolicyRow, bool]:
    """The row holding exactly `data`, created if new; returns (row, created). Does not commit."""
    digest = hashlib.sha256(data).hexdigest()
    existing = session.scalar(select(PolicyRow).where(PolicyRow.sha256 == digest).order_by(PolicyRow.id).limit(1))
    if existing is not None:
        return existing, False
    name_of_layout = "default" if policy.layout.sha256 == default_layout().sha256 else "from-policy"
    layout_row, _ = store_layout(session, policy.layout, name_of_layout)
    row = PolicyRow(
        name=name or f"{policy.metadata.get('strategy', 'policy')}-seed{policy.metadata.get('seed', 0)}",
        sha256=digest, size_bytes=len(data), layout_id=layout_row.id,
        strategy=str(policy.metadata.get("strategy", "")), meta=policy.metadata, file=data,
        training_run_id=training_run_id,
    )
    session.add(row)
    session.flush()
    return row, True


def upload_policy(session: Session, data: bytes, name: str | None, layout_id: int | None) -> tuple[PolicyRow, bool]:
    layout_text = get_layout(session, layout_id).text if layout_id is not None else None
    policy = validate_policy(data, layout_text)
    row, created = store_policy(session, data, policy, name)
    session.commit()
    return row, created


def list_policies(session: Session) -> list[PolicyRow]:
    return list(session.scalars(select(PolicyRow).order_by(PolicyRow.id)))


def get_policy(session: Session, policy_id: int, field: str = "policy_id") -> PolicyRow:
    row = session.get(PolicyRow, policy_id)
    if row is None:
        raise NotFound(f"no policy with id {policy_id}", field=field)
    return row


def policy_file(session: Session, policy_id: int) -> tuple[PolicyRow, bytes]:
    row = get_policy(session, policy_id)
    return row, row.file
