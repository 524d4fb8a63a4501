"""Policies: uploaded .npz files, validated by warehouse.policy before anything is written.

Before numpy sees a file it is checked as a zip archive: its members' sizes
once inflated (from the central directory, which is also what bounds what
`zipfile` will inflate) and the array sizes their .npy headers declare must
stay within `max_policy_inflated_bytes`, so a small file that inflates to
gigabytes is refused before it is inflated. The metadata must be strict JSON
(no NaN or Infinity) with strings every database stores (no NUL, valid
Unicode), and the layout inside it within `max_layout_cells`.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from typing import IO, Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from api.errors import Invalid, NotFound, TooLarge
from api.models import PolicyRow
from api.services.layouts import check_layout_size, get_layout, store_layout
from api.settings import Settings
from warehouse.layout import default_layout, parse_layout
from warehouse.policy import Policy, PolicyError, load_policy_bytes

NAME_LENGTH = 200  # policies.name is varchar(200)
STRATEGY_LENGTH = 40  # policies.strategy is varchar(40)


def read_upload(file: IO[bytes], limit: int) -> bytes:
    """The uploaded file's bytes, reading at most `limit` (413 past it). Blocking: call from a worker thread."""
    data = file.read(limit + 1)
    if len(data) > limit:
        raise TooLarge(f"the file is larger than {limit} bytes (WAREHOUSE_MAX_UPLOAD_BYTES)", field="file")
    return data


def check_archive(data: bytes, max_inflated: int) -> None:
    """Refuse a file that is not a zip archive, or whose contents would inflate past `max_inflated` bytes."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            members = archive.infolist()
            total = sum(m.file_size for m in members)
            if total > max_inflated:
                raise Invalid(
                    f"its contents inflate to {total} bytes, more than the limit of {max_inflated} "
                    "(WAREHOUSE_MAX_POLICY_INFLATED_BYTES)", field="file",
                )
            declared = 0
            for member in members:
                if not member.filename.endswith(".npy"):
                    continue
                with archive.open(member) as fp:
                    declared += _declared_bytes(fp, member.filename)
            if declared > max_inflated:
                raise Invalid(
                    f"its arrays declare {declared} bytes, more than the limit of {max_inflated} "
                    "(WAREHOUSE_MAX_POLICY_INFLATED_BYTES)", field="file",
                )
    except Invalid:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, ValueError, EOFError, OSError, RuntimeError) as exc:
        raise Invalid(f"not a valid npz/zip archive ({exc})", field="file") from None


def _declared_bytes(fp: IO[bytes], name: str) -> int:
    """The size of the array a .npy member's header declares (0 if the header is unreadable: numpy says why later)."""
    try:
        version = np.lib.format.read_magic(fp)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
        else:
            return 0
    except (ValueError, EOFError, SyntaxError, TypeError):
        return 0
    return int(math.prod(int(n) for n in shape)) * int(dtype.itemsize)


def _embedded_layout_text(data: bytes) -> str | None:
    """The layout text in a policy's metadata, read cheaply (None if it cannot be: load_policy_bytes says why)."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            if "metadata" not in npz.files:
                return None
            meta = json.loads(np.asarray(npz["metadata"]).astype(np.uint8).tobytes().decode())
    except Exception:
        return None
    text = meta.get("layout_text") if isinstance(meta, dict) else None
    return text if isinstance(text, str) else None


def _check_storable(value: Any, path: str) -> None:
    """Strict JSON that both databases store: finite numbers, strings without NUL and with valid Unicode."""
    stack: list[tuple[Any, str]] = [(value, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, float) and not math.isfinite(item):
            raise Invalid(f"{item!r} is not valid JSON (NaN and Infinity are refused)", field=where)
        if isinstance(item, str):
            _check_text(item, where)
        elif isinstance(item, dict):
            for key, sub in item.items():
                _check_text(str(key), where)
                stack.append((sub, f"{where}.{key}"))
        elif isinstance(item, list):
            stack.extend((sub, f"{where}.{i}") for i, sub in enumerate(item))


def _check_text(text: str, where: str) -> None:
    if "\x00" in text:
        raise Invalid("must not contain NUL characters", field=where)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise Invalid("is not valid Unicode (unpaired surrogate)", field=where) from None


def validate_policy(data: bytes, settings: Settings | None = None, layout_text: str | None = None) -> Policy:
    """The policy in `data`, or Invalid naming the field at fault (limits from `settings`, the defaults when None)."""
    settings = settings if settings is not None else Settings.model_construct()
    if not data:
        raise Invalid("the uploaded file is empty", field="file")
    check_archive(data, settings.max_policy_inflated_bytes)
    embedded = _embedded_layout_text(data)
    if embedded is not None:
        check_layout_size(embedded, settings.max_layout_cells, field="metadata.layout_text")
    try:
        policy = load_policy_bytes(data, parse_layout(layout_text) if layout_text is not None else None)
    except PolicyError as exc:
        field = "layout_id" if exc.field == "layout" else exc.field
        raise Invalid(exc.reason, field=field) from None
    except RecursionError:
        raise Invalid("nested too deeply", field="metadata") from None
    _check_storable(policy.metadata, "metadata")
    strategy = policy.metadata.get("strategy", "")
    if not isinstance(strategy, str) or len(strategy) > STRATEGY_LENGTH:
        raise Invalid(f"must be a string of at most {STRATEGY_LENGTH} characters", field="metadata.strategy")
    return policy


def store_policy(session: Session, data: bytes, policy: Policy, name: str | None, training_run_id: int | None = None) -> tuple[PolicyRow, bool]:
    """The row holding exactly `data`, created if new; returns (row, created). Does not commit."""
    digest = hashlib.sha256(data).hexdigest()
    existing = session.scalar(select(PolicyRow).where(PolicyRow.sha256 == digest).order_by(PolicyRow.id).limit(1))
    if existing is not None:
        return existing, False
    name_of_layout = "default" if policy.layout.sha256 == default_layout().sha256 else "from-policy"
    layout_row, _ = store_layout(session, policy.layout, name_of_layout)
    default_name = f"{policy.metadata.get('strategy', 'policy')}-seed{policy.metadata.get('seed', 0)}"[:NAME_LENGTH]
    row = PolicyRow(
        name=name or default_name,
        sha256=digest, size_bytes=len(data), layout_id=layout_row.id,
        strategy=str(policy.metadata.get("strategy", "")), meta=policy.metadata, file=data,
        training_run_id=training_run_id,
    )
    session.add(row)
    session.flush()
    return row, True


def upload_policy(
    session: Session, data: bytes, name: str | None, layout_id: int | None, settings: Settings | None = None
) -> tuple[PolicyRow, bool]:
    layout_text = get_layout(session, layout_id).text if layout_id is not None else None
    session.rollback()  # SQLite: no write lock held while the file is inflated and checked
    policy = validate_policy(data, settings, layout_text)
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
