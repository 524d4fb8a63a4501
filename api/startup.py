"""Start-up checks that turn bad configuration into one clear line instead of a traceback.

`load_settings` reads the WAREHOUSE_* environment and names the *variable* at
fault (not pydantic's field); `wait_for_database` makes the first connection,
retrying while the database is still starting (a container that came up
before PostgreSQL accepts connections), and says which database it could not
reach with its password hidden.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from api.settings import Settings

ENV_PREFIX = "WAREHOUSE_"


class StartupError(Exception):
    """The service cannot start; the message is one line naming what is wrong."""


def variable_name(field: str) -> str:
    """The environment variable behind a Settings field: ``tick_rate_hz`` -> ``WAREHOUSE_TICK_RATE_HZ``."""
    return f"{ENV_PREFIX}{field.upper()}"


def describe_validation_error(exc: ValidationError) -> str:
    """One line per problem, each naming the WAREHOUSE_* variable and the value it had."""
    parts = []
    for err in exc.errors():
        loc = [str(x) for x in err.get("loc", ()) if str(x)]
        msg = str(err.get("msg", "invalid value")).removeprefix("Value error, ")
        if loc:
            value = err.get("input")
            shown = "" if isinstance(value, dict) else f" (got {value!r})"
            parts.append(f"{variable_name(loc[0])}: {msg}{shown}")
        else:
            parts.append(msg)
    return "; ".join(parts)


def load_settings(**overrides: Any) -> Settings:
    """`Settings()` from the environment (plus `overrides`), or `StartupError` naming the variable."""
    try:
        return Settings(**overrides)
    except ValidationError as exc:
        raise StartupError(f"bad setting: {describe_validation_error(exc)}") from None


def safe_url(url: str) -> str:
    """`url` with its password replaced by ``***`` (as printed in logs and errors)."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # not even parseable: show no part that could be a secret
        return "<unparseable URL>"


def database_engine(url: str) -> Any:
    """An engine for `url`, or `StartupError` naming the variable for a malformed URL or a missing driver."""
    from sqlalchemy import create_engine
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    shown = safe_url(url)
    try:
        return create_engine(url)
    except (ArgumentError, NoSuchModuleError, ValueError) as exc:
        raise StartupError(
            f"WAREHOUSE_DATABASE_URL: cannot use {shown}: {_first_line(exc)} "
            "(expected e.g. sqlite:///./warehouse.db or postgresql+psycopg://user:password@host:5432/db)"
        ) from None
    except ImportError as exc:
        raise StartupError(f"WAREHOUSE_DATABASE_URL: the driver for {shown} is not installed ({exc.name})") from None


def check_database_url(url: str) -> None:
    """Fail at once (StartupError) for a URL no engine can be made of; connects to nothing."""
    database_engine(url).dispose()


def wait_for_database(
    url: str,
    *,
    attempts: int = 6,
    delay: float = 1.0,
    on_retry: Callable[[int, str], None] | None = None,
) -> None:
    """Connect once to `url` (retrying `attempts` times, `delay` s apart, doubling up to 5 s).

    A malformed URL or a missing driver fails at once; a refused or timed-out
    connection is retried. Raises `StartupError` with the URL, password hidden.
    """
    from sqlalchemy import text
    from sqlalchemy.exc import OperationalError

    shown = safe_url(url)
    if url.startswith("sqlite"):
        attempts = 1  # a file: retrying cannot help
    engine = database_engine(url)
    try:
        wait = delay
        for attempt in range(1, attempts + 1):
            try:
                with engine.connect() as conn:
                    conn.execute(text("SELECT 1"))
                return
            except OperationalError as exc:
                reason = _first_line(exc.orig if exc.orig is not None else exc)
                if attempt == attempts:
                    raise StartupError(
                        f"cannot connect to the database {shown} after {attempts} attempts: {reason}"
                    ) from None
                if on_retry is not None:
                    on_retry(attempt, reason)
                time.sleep(wait)
                wait = min(wait * 2, 5.0)
    finally:
        engine.dispose()


MIN_FREE_DISK_BYTES = 64 * 1024
"""Free space the disk of an SQLite database must have for the service to start (a few pages to write)."""


def _mount_point(path: Path) -> Path:
    path = path.resolve()
    while not os.path.ismount(path) and path.parent != path:
        path = path.parent
    return path


def check_sqlite_disk(url: str, min_free: int = MIN_FREE_DISK_BYTES) -> None:
    """For an SQLite file: checkpoint and truncate its write-ahead log (what a stop on a full disk may have
    left), then `StartupError` naming the disk and the file when the disk is full (less than `min_free`
    bytes free, or SQLite says so). Nothing for PostgreSQL or an in-memory database."""
    from sqlalchemy.engine import make_url

    name = make_url(url).database if url.startswith("sqlite") else None
    if not name or name == ":memory:" or name.startswith("file:"):
        return
    path = Path(name).expanduser().resolve()
    if not path.parent.is_dir():
        return  # sqlite3 names the missing folder itself
    mount = _mount_point(path.parent)

    def full(why: str) -> StartupError:
        return StartupError(f"the disk holding the database file {path} is full ({mount}: {why}); "
                            "free some space on it (or move the database) and start again")

    if path.exists():
        import sqlite3

        try:
            conn = sqlite3.connect(path, timeout=5.0, isolation_level=None)
            try:
                conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            finally:
                conn.close()
        except sqlite3.OperationalError as exc:  # on a full disk SQLite may say "disk I/O error" (no room for its -shm file)
            if "full" in str(exc) or shutil.disk_usage(path.parent).free < min_free:
                raise full(f"{shutil.disk_usage(path.parent).free} bytes free; SQLite: {exc}") from None
            raise StartupError(f"cannot open the database file {path}: {_first_line(exc)}") from None
    free = shutil.disk_usage(path.parent).free
    if free < min_free:
        raise full(f"{free} bytes free")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def field_docs() -> dict[str, str]:
    """Each Settings field's attribute docstring (the text under it in api/settings.py)."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(Settings)))
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for node, following in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)):
            docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def settings_reference(width: int = 100) -> str:
    """The WAREHOUSE_* variables with their defaults and meaning, generated from `Settings`."""
    import textwrap

    docs = field_docs()
    lines = ["settings (environment variables, or a .env file in the current folder):"]
    for name, info in Settings.model_fields.items():
        default = info.get_default(call_default_factory=True)
        shown = "unset" if default is None else repr(default) if isinstance(default, str) else str(default)
        lines.append(f"  {variable_name(name)} (default: {shown})")
        text = docs.get(name, info.description or "")
        if text:
            lines.extend(textwrap.wrap(text, width=width, initial_indent="      ", subsequent_indent="      "))
    return "\n".join(lines) + "\n\n"
