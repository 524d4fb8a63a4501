"""`warehouse serve`: run the delivery service (uvicorn), and the lock that keeps a served SQLite file safe.

While it runs on a SQLite file, `serve` holds a shared `flock` on ``<database>.serve-lock`` (with its
process id written in it). `warehouse demo`, which replaces its database on every run, takes the lock
exclusively first and refuses while a server holds it (`DatabaseInUse`). The lock goes with the
process, so a killed server leaves nothing stale behind.
"""

from __future__ import annotations

import argparse
import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from warehouse.cli import UsageError, add_command, examples


class DatabaseInUse(Exception):
    """Another process (a `warehouse serve`, or a `warehouse demo`) holds the database's lock."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    s = add_command(sub, "serve", "run the delivery service (uvicorn)",
                    epilog=examples("warehouse serve", "WAREHOUSE_API_KEY=s3cret warehouse serve --port 8080",
                                    "warehouse serve --database-url postgresql+psycopg://user:pw@127.0.0.1:5432/warehouse"))
    s.epilog_factory = _settings_help
    s.add_argument("--host", default="127.0.0.1", help="address to listen on")
    s.add_argument("--port", type=int, default=8000, help="port to listen on")
    s.add_argument("--database-url", help="SQLAlchemy URL (default: WAREHOUSE_DATABASE_URL or embedded SQLite)")
    s.set_defaults(func=run)


def _settings_help() -> str:
    """The WAREHOUSE_* settings, generated from api.settings.Settings (so this list stays true)."""
    from api.startup import settings_reference

    return settings_reference()


def run(args: argparse.Namespace) -> int:
    from api.server import serve
    from api.startup import StartupError, load_settings

    try:
        settings = load_settings() if args.database_url is None else load_settings(database_url=args.database_url)
        with serving(sqlite_file(settings.database_url)):
            serve(host=args.host, port=args.port, database_url=args.database_url)
    except StartupError as exc:
        raise UsageError(str(exc)) from None
    except DatabaseInUse as exc:
        raise UsageError(str(exc)) from None
    return 0


def sqlite_file(url: str) -> Path | None:
    """The file of a SQLite URL (``sqlite:///out/demo/demo.db``), None for other databases and in-memory SQLite."""
    if not url.startswith("sqlite"):
        return None
    from sqlalchemy.engine import make_url

    try:
        database = make_url(url).database
    except Exception:  # noqa: BLE001 - a malformed URL is the service's to report
        return None
    if not database or database == ":memory:" or database.startswith("file:"):
        return None
    return Path(database).resolve()


def lock_file(database: Path) -> Path:
    """The lock beside a SQLite database file."""
    return database.with_name(database.name + ".serve-lock")


def _holder(fh: IO[str]) -> str:
    fh.seek(0)
    return fh.read().strip() or "another process"


@contextmanager
def serving(database: Path | None) -> Iterator[None]:
    """Hold `database`'s lock shared while a server runs on it (nothing for None: not a SQLite file)."""
    if database is None:
        yield
        return
    database.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_file(database), "a+", encoding="utf-8") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatabaseInUse(f"{database}: being replaced by {_holder(fh)}; wait for it to finish") from None
        fh.truncate(0)
        fh.write(f"a running `warehouse serve` (pid {os.getpid()})\n")
        fh.flush()
        yield


@contextmanager
def replacing(database: Path) -> Iterator[None]:
    """Hold `database`'s lock exclusively while it is deleted and rebuilt, or raise `DatabaseInUse`
    naming the server that holds it."""
    database.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_file(database), "a+", encoding="utf-8") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatabaseInUse(f"{database} is held by {_holder(fh)}: stop that server, or give the demo "
                                "another --out folder") from None
        fh.truncate(0)
        fh.write(f"a running `warehouse demo` (pid {os.getpid()})\n")
        fh.flush()
        yield
