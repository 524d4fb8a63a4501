"""Engines, sessions and schema migrations.

SQLite runs in WAL mode, and writing transactions start with BEGIN IMMEDIATE
so that a read-then-write transaction never fails on a lock upgrade while a
fleet thread writes; reads (sessions opened with ``read_only``) start a plain
deferred BEGIN and never wait for writers. Writers of one process queue on an
in-process lock that waits at most ``lock_timeout`` seconds (or the execution
option ``warehouse_lock_timeout``, what a request still may wait): past that the
transaction is refused with `DatabaseBusy` (a 503 for a request, a retry for
the fleet threads and the lease supervisor), so no thread can wait for ever.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import Connection, Dialect
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.types import DateTime, TypeDecorator


def utcnow() -> datetime:
    return datetime.now(UTC)


class UtcDateTime(TypeDecorator[datetime]):
    """A timezone-aware UTC timestamp on every backend (SQLite stores naive text, so attach UTC on read)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("timestamps must be timezone-aware")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


def is_sqlite(url: str) -> bool:
    return url.startswith("sqlite")


DEFAULT_LOCK_TIMEOUT = 10.0
# Connections kept open: as many as the request threadpool (40 threads) and a few fleets use at once. With
# fewer, each request beyond the pool's size opens a connection and closes it again when done, which costs a
# PostgreSQL backend start every time.
POOL_SIZE, MAX_OVERFLOW = 40, 20


class DatabaseBusy(RuntimeError):
    """SQLite's write lock stayed taken for longer than the lock timeout: try again later."""


def make_engine(url: str, lock_timeout: float = DEFAULT_LOCK_TIMEOUT) -> Engine:
    """An engine for `url`, with the SQLite pragmas and transaction handling described above."""
    if not is_sqlite(url):
        # No server-side prepared statements: the intake's batch statements differ in length from batch to
        # batch, so psycopg's prepare bookkeeping (after 5 runs of a text, up to 100 kept) was client CPU spent
        # on statements seldom run again (py-spy: psycopg's prepare path was a top cost of the intake threads).
        return create_engine(url, pool_pre_ping=True, pool_size=POOL_SIZE, max_overflow=MAX_OVERFLOW,
                             connect_args={"prepare_threshold": None})
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30.0}, pool_size=POOL_SIZE, max_overflow=MAX_OVERFLOW)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None  # we emit BEGIN ourselves
        cur = dbapi_connection.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA busy_timeout=30000")
        cur.close()

    # Writers queue on a lock in this process instead of in SQLite's busy handler, whose
    # growing sleeps (up to 100 ms a retry) would set the latency of every contended write.
    write_lock = threading.Lock()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        if conn.get_execution_options().get("warehouse_read_only"):
            conn.exec_driver_sql("BEGIN DEFERRED")
            return
        timeout = conn.get_execution_options().get("warehouse_lock_timeout", lock_timeout)
        if not write_lock.acquire(timeout=timeout):
            raise DatabaseBusy(f"the database stayed locked by other writers for {lock_timeout:g} s")
        conn.info["warehouse_write_lock"] = True
        try:
            conn.exec_driver_sql("BEGIN IMMEDIATE")
        except BaseException:
            _release(conn)
            raise

    def _release(conn: Connection) -> None:
        if conn.info.pop("warehouse_write_lock", False):
            write_lock.release()

    event.listen(engine, "commit", lambda conn: _release(conn))
    event.listen(engine, "rollback", lambda conn: _release(conn))
    return engine


class Database:
    """One engine and its session factories; owned by an app (or a training worker)."""

    def __init__(self, url: str, lock_timeout: float = DEFAULT_LOCK_TIMEOUT) -> None:
        self.url = url
        self.engine = make_engine(url, lock_timeout)
        self._write = sessionmaker(bind=self.engine, expire_on_commit=False)
        # Reads see one snapshot: on SQLite a deferred transaction is one; on PostgreSQL, REPEATABLE READ
        # (READ COMMITTED would let the fleet row and the robots of one answer come from different ticks).
        read_options: dict[str, Any] = {"warehouse_read_only": True}
        if not is_sqlite(url):
            read_options["isolation_level"] = "REPEATABLE READ"
        self.read_engine = self.engine.execution_options(**read_options)
        """The engine of read-only transactions (one snapshot each; on SQLite they never take the write lock)."""
        self._read = sessionmaker(bind=self.read_engine, expire_on_commit=False)
        # On PostgreSQL a single statement sees one snapshot in any isolation level; in autocommit it costs
        # no BEGIN and no ROLLBACK round trip. SQLite's read transactions cost no round trip at all.
        self.statement_engine = self.read_engine if is_sqlite(url) else self.engine.execution_options(isolation_level="AUTOCOMMIT")
        """The engine of reads made of one statement."""

    def session(self, *, read_only: bool = False) -> Session:
        return (self._read if read_only else self._write)()

    @contextmanager
    def transaction(self) -> Iterator[Session]:
        """A writing session that commits on success and rolls back on error."""
        with self._write() as session, session.begin():
            yield session

    def dispose(self) -> None:
        self.engine.dispose()


def migrations_dir() -> Path:
    """api/migrations, wherever the package is installed."""
    return Path(str(resources.files("api").joinpath("migrations")))


def alembic_config(url: str) -> Any:
    """An Alembic Config built in code (no alembic.ini needed): script location and URL."""
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(migrations_dir()))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


@contextmanager
def migration_connection(engine: Engine) -> Iterator[Connection]:
    """A connection inside one transaction, to run migrations on; commits on success.

    On SQLite, foreign keys are off meanwhile and checked before the commit:
    batch migrations recreate a table (copy, drop, rename), and dropping a
    table that other rows reference fails while they are enforced. This is
    SQLite's own procedure for schema changes (lang_altertable.html, "Making
    Other Kinds Of Table Schema Changes"); the pragma only takes effect
    outside a transaction, hence before BEGIN.
    """
    sqlite = engine.dialect.name == "sqlite"
    with engine.connect() as connection:
        if sqlite:
            connection.connection.driver_connection.execute("PRAGMA foreign_keys=OFF")  # type: ignore[union-attr]
        try:
            with connection.begin():
                yield connection
                if sqlite:
                    broken = connection.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
                    if broken:
                        raise RuntimeError(f"the migration left rows whose foreign keys point nowhere: {broken[:5]}")
        finally:
            if sqlite:
                connection.connection.driver_connection.execute("PRAGMA foreign_keys=ON")  # type: ignore[union-attr]


def _alembic(url: str, action: str, revision: str) -> tuple[str | None, str | None]:
    from alembic import command
    from alembic.runtime.migration import MigrationContext

    engine = make_engine(url)
    try:
        with migration_connection(engine) as connection:
            before = MigrationContext.configure(connection).get_current_revision()
            cfg = alembic_config(url)
            cfg.attributes["connection"] = connection
            getattr(command, action)(cfg, revision)
            after = MigrationContext.configure(connection).get_current_revision()
    finally:
        engine.dispose()
    return before, after


def upgrade(url: str, revision: str = "head") -> tuple[str | None, str | None]:
    """Bring the schema at `url` up to `revision` (Alembic's upgrade, run programmatically).

    Returns the revision before and after (None: no schema yet).
    """
    return _alembic(url, "upgrade", revision)


def downgrade(url: str, revision: str) -> tuple[str | None, str | None]:
    """Take the schema at `url` back down to `revision` (Alembic's downgrade); the revisions before and after."""
    return _alembic(url, "downgrade", revision)
