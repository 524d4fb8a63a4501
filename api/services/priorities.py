"""The route priorities of a request (`POST /fleets`, `POST /training-runs`), checked and made storable."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from api.errors import Invalid
from warehouse.route import Priorities, RouteError


def stored_priorities(body: BaseModel | None) -> dict[str, Any] | None:
    """The request's priorities as stored on the row (None: none given); a weight the schema's bounds let through
    but `warehouse.route.Priorities` refuses is an `Invalid` naming its field (``priorities.NAME``)."""
    if body is None:
        return None
    try:
        return Priorities.from_dict(body.model_dump()).as_dict()
    except RouteError as exc:  # the schema's bounds are the same; this names any it missed
        text = str(exc)
        head, _, reason = text.partition(": ")
        raise Invalid(reason or text, field=f"priorities.{head.split()[-1]}" if reason else "priorities") from None
