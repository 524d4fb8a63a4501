"""API keys: named keys with roles (stored as sha256 of the token), the admin key from the
settings, who a presented token belongs to, and a token-bucket rate limit per key.

A token is 32 random bytes (URL-safe base64, prefixed ``wh_``), so a plain sha256 is enough
to store it: there is nothing to brute-force that a slow hash would protect.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import math
import re
import secrets
import threading
import time
from dataclasses import dataclass
from datetime import datetime
from typing import Literal, cast, get_args

from sqlalchemy import delete, select
from sqlalchemy.exc import IntegrityError, SQLAlchemyError
from sqlalchemy.orm import Session

from api.db import Database
from api.errors import Conflict, Invalid, NotFound, ServiceUnavailable
from api.models import ApiKeyRow

log = logging.getLogger("api.keys")

Role = Literal["viewer", "operator", "admin"]
ROLES: tuple[Role, ...] = get_args(Role)
"""From the least to the most allowed: each role may do what the roles before it may."""
ENV_KEY_NAME = "WAREHOUSE_API_KEY"
"""The name the admin key from the settings goes by (in 403 messages and rate-limit buckets)."""
TOKEN_PREFIX = "wh_"
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


def role_allows(role: str, needed: Role) -> bool:
    return role in ROLES and ROLES.index(role) >= ROLES.index(needed)


def token_sha256(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def new_token() -> str:
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


@dataclass(frozen=True)
class Principal:
    """Who made a request: a named key, the admin key of the settings, or nobody (the service is open)."""

    name: str | None
    role: Role

    @property
    def open(self) -> bool:
        return self.name is None


OPEN = Principal(None, "admin")


@dataclass(frozen=True)
class KeyInfo:
    name: str
    role: Role
    prefix: str
    created_at: datetime


@dataclass(frozen=True)
class CreatedKey(KeyInfo):
    token: str
    """The only time the token is seen: it is stored hashed."""


def _info(row: ApiKeyRow) -> KeyInfo:
    return KeyInfo(name=row.name, role=row.role, prefix=row.prefix, created_at=row.created_at)  # type: ignore[arg-type]


def check_name(name: str) -> str:
    if not NAME_PATTERN.fullmatch(name):
        raise Invalid("a key name is 1-100 letters, digits, '.', '_' or '-', starting with a letter or digit", field="name")
    return name


def check_role(role: str) -> Role:
    if role not in ROLES:
        raise Invalid(f"unknown role {role!r}; one of {', '.join(ROLES)}", field="role")
    return role


# ------------------------------------------------------------------- storage
def create_key(session: Session, name: str, role: str) -> CreatedKey:
    """Store a new key and return it with its token (409 if the name is taken)."""
    check_name(name)
    checked = check_role(role)
    if session.scalar(select(ApiKeyRow.id).where(ApiKeyRow.name == name)) is not None:
        raise Conflict(f"a key named {name!r} exists; revoke it first or pick another name", field="name")
    token = new_token()
    row = ApiKeyRow(name=name, role=checked, token_sha256=token_sha256(token), prefix=token[:10])
    session.add(row)
    try:
        session.commit()
    except IntegrityError:  # the same name created concurrently
        session.rollback()
        raise Conflict(f"a key named {name!r} exists; revoke it first or pick another name", field="name") from None
    return CreatedKey(name=row.name, role=checked, prefix=row.prefix, created_at=row.created_at, token=token)


def list_keys(session: Session) -> list[KeyInfo]:
    return [_info(r) for r in session.scalars(select(ApiKeyRow).order_by(ApiKeyRow.name))]


def revoke_key(session: Session, name: str) -> None:
    """Delete the key called `name` (404 if there is none): its token stops working."""
    deleted = session.execute(delete(ApiKeyRow).where(ApiKeyRow.name == name)).rowcount  # type: ignore[attr-defined]
    if not deleted:
        session.rollback()
        raise NotFound(f"no key named {name!r}", field="name")
    session.commit()


# ------------------------------------------------------------------- lookup
class KeyStore:
    """The named keys as this process last read them (re-read after `refresh_seconds`), and the admin key.

    The service is open (every request allowed, as before keys existed) exactly when no admin key
    is configured and the database holds no named key.
    """

    def __init__(self, db: Database, admin_key: str | None, refresh_seconds: float) -> None:
        self.db = db
        self.admin_key = admin_key
        self.refresh_seconds = refresh_seconds
        self._by_hash: dict[str, Principal] | None = None
        self._loaded_at = -math.inf
        self._lock = threading.Lock()

    def invalidate(self) -> None:
        """Forget the copy (after creating or revoking a key here): the next lookup reads the database."""
        self._loaded_at = -math.inf

    def fresh(self) -> bool:
        """Whether `authenticate` can answer from the copy in memory, without reading the database."""
        return self._by_hash is not None and time.monotonic() - self._loaded_at < self.refresh_seconds

    def _named(self) -> dict[str, Principal]:
        """Blocking (reads the database when the copy is stale): call it from a worker thread."""
        now = time.monotonic()
        if self._by_hash is not None and now - self._loaded_at < self.refresh_seconds:
            return self._by_hash
        with self._lock:
            if self._by_hash is not None and time.monotonic() - self._loaded_at < self.refresh_seconds:
                return self._by_hash
            try:
                with self.db.session(read_only=True) as session:
                    rows = session.execute(select(ApiKeyRow.token_sha256, ApiKeyRow.name, ApiKeyRow.role)).all()
            except SQLAlchemyError as exc:
                if self._by_hash is not None:
                    log.warning("could not re-read the API keys (keeping the previous ones): %s", exc.__class__.__name__)
                    return self._by_hash
                # Fail closed: without the key table nobody can tell who may do what.
                raise ServiceUnavailable("the API keys could not be read from the database; try again", field=None) from None
            self._by_hash = {h: Principal(name, cast(Role, role)) for h, name, role in rows}
            self._loaded_at = time.monotonic()
            return self._by_hash

    def authenticate(self, token: str | None) -> Principal | None:
        """The principal `token` belongs to; OPEN when the service is open; None for a missing or unknown key."""
        named = self._named()
        if self.admin_key is None and not named:
            return OPEN
        if token is None or not token:
            return None
        if self.admin_key is not None and hmac.compare_digest(token.encode(), self.admin_key.encode()):
            return Principal(ENV_KEY_NAME, "admin")
        digest = token_sha256(token).encode()
        found: Principal | None = None
        for stored, principal in named.items():  # every stored hash, compared in constant time, no early exit
            if hmac.compare_digest(stored.encode(), digest):
                found = principal
        return found


# ------------------------------------------------------------------- rate limit
class RateLimiter:
    """A token bucket per identity, in memory: `burst` requests at once, refilled at `rate` a second.

    `rate` 0 disables the limit. Buckets that are full again are forgotten once there are many.
    """

    MAX_BUCKETS = 10_000

    def __init__(self, rate: float, burst: int) -> None:
        self.rate = rate
        self.burst = float(burst)
        self._buckets: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def acquire(self, identity: str) -> float:
        """Take one request from `identity`'s bucket: 0.0 if allowed, else the seconds until one is free."""
        if self.rate <= 0:
            return 0.0
        now = time.monotonic()
        with self._lock:
            tokens, at = self._buckets.get(identity, (self.burst, now))
            tokens = min(self.burst, tokens + (now - at) * self.rate)
            if tokens >= 1.0:
                self._buckets[identity] = (tokens - 1.0, now)
                if len(self._buckets) > self.MAX_BUCKETS:
                    self._prune(now)
                return 0.0
            self._buckets[identity] = (tokens, now)
            return (1.0 - tokens) / self.rate

    def _prune(self, now: float) -> None:
        full = [k for k, (tokens, at) in self._buckets.items() if tokens + (now - at) * self.rate >= self.burst]
        for k in full:
            del self._buckets[k]
