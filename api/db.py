"""Engines, sessions and schema migrations.

SQLite runs in WAL mode, and writing transactions start with BEGIN IMMEDIATE
so that a read-then-write transaction never fails on a lock upgrade while a
fleet thread writes; reads (sessions opened with ``read_only``) start a plain
deferred BEGIN and never wait for writers. Writers of one process queue on an
in-process lock that waits at most ``lock_timeout`` seconds (or the execution
option ``warehouse_lock_timeout``, what a request still may wait): past that the
transaction is refused with `DatabaseBusy` (a 503 for a request, a retry for
the fleet threads and the lease supervisor), so no thread can wait for ever.

Every other wait is bounded too (`DatabaseLimits`, from the settings): on PostgreSQL the connection
timeout, `lock_timeout`, `statement_timeout` and `idle_in_transaction_session_timeout` of every
connection (so a stopped peer's open transaction is ended by the server and cannot block this process);
on SQLite the busy timeout. SQLite's write-ahead log is kept short by a small `wal_autocheckpoint`, a
`journal_size_limit` and a periodic `wal_checkpoint(TRUNCATE)` (`Database.start_checkpoints`), so that
it cannot fill a small volume. `database_failure` says which of these failures an exception is.

Test-only: a process started with `WAREHOUSE_TEST_PAUSE_FILE` set (read once, at import) stops itself
with SIGSTOP at a named point inside a writing transaction, once, when that file exists and names the
point (`PAUSE_POINTS`); the fault tests and the fault suite use it to freeze a service exactly while it
holds a written, uncommitted transaction. Without the variable no hook is installed.
"""

from __future__ import annotations

import logging
import os
import signal
import sqlite3
import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import Connection, Dialect
from sqlalchemy.exc import DBAPIError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.types import DateTime, TypeDecorator

from api.logs import BUSY, DISK_FULL, UNREACHABLE, OutageLog

if TYPE_CHECKING:
    from api.settings import Settings

log = logging.getLogger("api.db")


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


_WRITE_LOCKS: weakref.WeakKeyDictionary[Engine, threading.Lock] = weakref.WeakKeyDictionary()
"""Each SQLite engine's in-process write lock (see `make_engine`)."""


class DatabaseBusy(RuntimeError):
    """SQLite's write lock stayed taken for longer than the lock timeout: try again later."""


@dataclass(frozen=True)
class DatabaseLimits:
    """The bounds on database waits and on SQLite's journal (see the module docstring); 0 turns a PostgreSQL one off."""

    connect_timeout: int = 5
    statement_timeout: float = 120.0
    pg_lock_timeout: float = 2.0
    idle_in_transaction: float = 5.0
    sqlite_busy_timeout: float = 30.0
    wal_autocheckpoint_pages: int = 200
    journal_size_limit: int = 4 * 1024 * 1024

    @classmethod
    def from_settings(cls, settings: Settings) -> DatabaseLimits:
        return cls(connect_timeout=settings.db_connect_timeout_seconds, statement_timeout=settings.db_statement_timeout_seconds,
                   pg_lock_timeout=settings.db_pg_lock_timeout_seconds, idle_in_transaction=settings.db_idle_in_transaction_seconds,
                   sqlite_busy_timeout=settings.sqlite_busy_timeout_seconds,
                   wal_autocheckpoint_pages=settings.sqlite_wal_autocheckpoint_pages,
                   journal_size_limit=settings.sqlite_journal_size_limit_bytes)

    @classmethod
    def for_migrations(cls) -> DatabaseLimits:
        """No statement or lock timeout: a migration may rewrite a large table."""
        return cls(statement_timeout=0.0, pg_lock_timeout=0.0, idle_in_transaction=0.0)

    def pg_connect_args(self) -> dict[str, Any]:
        """libpq connection arguments: the connection timeout, and the server-side timeouts as startup options."""
        options = " ".join(f"-c {name}={int(seconds * 1000)}" for name, seconds in (
            ("lock_timeout", self.pg_lock_timeout), ("statement_timeout", self.statement_timeout),
            ("idle_in_transaction_session_timeout", self.idle_in_transaction)))
        return {"connect_timeout": self.connect_timeout, "options": options}


def make_engine(url: str, lock_timeout: float = DEFAULT_LOCK_TIMEOUT, limits: DatabaseLimits | None = None) -> Engine:
    """An engine for `url`, with the SQLite pragmas and transaction handling described above."""
    limits = limits if limits is not None else DatabaseLimits.for_migrations()
    if not is_sqlite(url):
        # No server-side prepared statements: the intake's batch statements differ in length from batch to
        # batch, so psycopg's prepare bookkeeping (after 5 runs of a text, up to 100 kept) was client CPU spent
        # on statements seldom run again (py-spy: psycopg's prepare path was a top cost of the intake threads).
        return create_engine(url, pool_pre_ping=True, pool_size=POOL_SIZE, max_overflow=MAX_OVERFLOW,
                             connect_args={"prepare_threshold": None, **limits.pg_connect_args()})
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": limits.sqlite_busy_timeout},
                           pool_size=POOL_SIZE, max_overflow=MAX_OVERFLOW)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None  # we emit BEGIN ourselves
        cur = dbapi_connection.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute(f"PRAGMA busy_timeout={int(limits.sqlite_busy_timeout * 1000)}")
        cur.execute(f"PRAGMA wal_autocheckpoint={int(limits.wal_autocheckpoint_pages)}")
        cur.execute(f"PRAGMA journal_size_limit={int(limits.journal_size_limit)}")
        cur.close()

    # Writers queue on a lock in this process instead of in SQLite's busy handler, whose
    # growing sleeps (up to 100 ms a retry) would set the latency of every contended write.
    write_lock = threading.Lock()
    _WRITE_LOCKS[engine] = write_lock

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


_PG_BUSY = frozenset({"55P03", "57014", "40001", "40P01"})  # lock_timeout, statement_timeout/cancel, serialisation, deadlock
_PG_DISK_FULL = frozenset({"53100"})


def database_failure(exc: BaseException) -> tuple[str, str] | None:
    """(kind, reason) when `exc` is a transient database failure a request answers with 503, else None.

    kind is `api.logs.UNREACHABLE` (connection refused, lost or timed out, server shutting down),
    `BUSY` (a lock or statement timeout, SQLite's busy lock, a full pool, a serialisation failure) or
    `DISK_FULL`. Recognises SQLAlchemy's wrapped errors and the drivers' own (psycopg, sqlite3), which
    the intake's own connections raise unwrapped. reason is one line, without SQL.
    """
    if isinstance(exc, DatabaseBusy):
        return BUSY, str(exc)
    if isinstance(exc, PoolTimeout):
        return BUSY, "no database connection free in the pool"
    original: BaseException = exc.orig if isinstance(exc, DBAPIError) and exc.orig is not None else exc
    if isinstance(exc, DBAPIError) and exc.connection_invalidated:
        return UNREACHABLE, _first_line(original)
    if isinstance(original, sqlite3.OperationalError):
        name = getattr(original, "sqlite_errorname", "")
        if name.startswith("SQLITE_FULL") or "disk is full" in str(original):
            return DISK_FULL, "the disk holding the SQLite database is full"
        if name.startswith(("SQLITE_IOERR", "SQLITE_CANTOPEN")) or str(original).startswith(("disk I/O error", "unable to open")):
            return UNREACHABLE, _first_line(original)
        return BUSY, _first_line(original)
    try:
        import psycopg
    except ImportError:  # pragma: no cover - PostgreSQL support not installed
        return None
    if not isinstance(original, psycopg.Error):
        return None
    state = original.sqlstate or ""
    if state in _PG_DISK_FULL:
        return DISK_FULL, "the disk holding the PostgreSQL database is full"
    if state in _PG_BUSY:
        return BUSY, _first_line(original)
    # Connection exceptions (08), the server ending the session (57P: shut down, crashed, idle in transaction
    # too long: 25P03), or no server state at all (refused, lost): the database cannot be reached.
    if state.startswith(("08", "57P")) or state == "25P03" or isinstance(original, psycopg.OperationalError | psycopg.InterfaceError):
        return UNREACHABLE, _first_line(original)
    return None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return f"{type(exc).__name__}: {text.splitlines()[0]}"


PAUSE_FILE_ENV = "WAREHOUSE_TEST_PAUSE_FILE"
_PAUSE_FILE = os.environ.get(PAUSE_FILE_ENV) or None
PAUSE_POINTS = {
    "task_insert": "after a task row is inserted (a request with an Idempotency-Key), before its transaction commits",
    "fleet_write": "after a fleet's tick has written (and locked) its fleet row, before that transaction commits",
}
"""The test-only pause points (see the module docstring): a name, and where the process stops."""


def _pause_point(statement: str, rowcount: int) -> str | None:
    head = statement.lstrip()[:40].upper()
    if head.startswith(("INSERT INTO TASKS ", "WITH ")) and "INSERT INTO tasks " in statement:  # PostgreSQL: in a WITH clause
        return "task_insert"
    if head.startswith("UPDATE FLEETS SET") and "rng_state=" in statement and rowcount == 1:
        return "fleet_write"
    return None


def _driver_in_transaction(conn: Connection) -> bool:
    """The driver's own connection is inside an open transaction (not autocommit: the statement is not yet committed)."""
    driver = conn.connection.driver_connection
    info = getattr(driver, "info", None)
    if info is not None and hasattr(info, "transaction_status"):  # psycopg
        return bool(info.transaction_status == 2)  # psycopg.pq.TransactionStatus.INTRANS
    return bool(getattr(driver, "in_transaction", False))  # sqlite3


def install_pause_points(engine: Engine, trigger: Path) -> None:
    """Test-only: SIGSTOP this process at the point `trigger` names, once, when it exists (see `PAUSE_POINTS`)."""
    lock = threading.Lock()

    @event.listens_for(engine, "after_cursor_execute")
    def _maybe_pause(conn: Connection, cursor: Any, statement: str, *_args: Any) -> None:
        if not trigger.exists():
            return
        point = _pause_point(statement, getattr(cursor, "rowcount", -1))
        if point is None or not _driver_in_transaction(conn):
            return
        with lock:
            try:
                if trigger.read_text().strip() != point:
                    return
                trigger.unlink()
            except OSError:  # another thread took it first
                return
        log.warning("test pause point %s reached: this process stops itself (SIGSTOP) inside the transaction (thread %s)", point,
                    threading.current_thread().name)
        os.kill(os.getpid(), signal.SIGSTOP)


class Database:
    """One engine and its session factories; owned by an app (or a training worker)."""

    def __init__(self, url: str, lock_timeout: float = DEFAULT_LOCK_TIMEOUT, limits: DatabaseLimits | None = None) -> None:
        self.url = url
        self.limits = limits if limits is not None else DatabaseLimits()
        self.engine = make_engine(url, lock_timeout, self.limits)
        if _PAUSE_FILE is not None:
            install_pause_points(self.engine, Path(_PAUSE_FILE))
        self.outage = OutageLog(logging.getLogger("api.db"))
        """One warning line when the database becomes unavailable, one when it is back."""
        if not is_sqlite(url):  # a new connection: the server is reachable again
            event.listen(self.engine, "connect", lambda *_: self.outage.succeeded(wrote=False))
        self._checkpoints: threading.Thread | None = None
        self._stop_checkpoints = threading.Event()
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

    def pg_connect_args(self) -> dict[str, Any]:
        """The libpq arguments this database's own psycopg connections use (the timeouts of `limits`)."""
        return self.limits.pg_connect_args()

    def start_checkpoints(self, every: float) -> None:
        """SQLite: checkpoint and truncate the write-ahead log every `every` seconds in a thread (nothing elsewhere)."""
        if not is_sqlite(self.url) or self._checkpoints is not None:
            return
        self._stop_checkpoints.clear()
        self._checkpoints = threading.Thread(target=self._checkpoint_loop, args=(every,), name="sqlite-checkpoint", daemon=True)
        self._checkpoints.start()

    def stop_checkpoints(self) -> None:
        self._stop_checkpoints.set()
        if self._checkpoints is not None:
            self._checkpoints.join(5.0)
            self._checkpoints = None

    def checkpoint(self) -> tuple[int, int, int] | None:
        """SQLite: `PRAGMA wal_checkpoint(TRUNCATE)` under the write lock (busy, log pages, pages checkpointed);
        None when a writer kept the lock for a second (the next period tries again)."""
        write_lock = _WRITE_LOCKS[self.engine]
        if not write_lock.acquire(timeout=1.0):
            return None
        try:
            with self.engine.connect() as conn:
                driver = conn.connection.driver_connection
                row = driver.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()  # type: ignore[union-attr]
                return (int(row[0]), int(row[1]), int(row[2])) if row is not None else None
        finally:
            write_lock.release()

    def _checkpoint_loop(self, every: float) -> None:
        while not self._stop_checkpoints.wait(every):
            try:
                self.checkpoint()
            except Exception as exc:  # a full disk, a missing file: the next period tries again
                log.debug("WAL checkpoint failed: %s", exc)

    def dispose(self) -> None:
        self.stop_checkpoints()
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

    engine = make_engine(url, limits=DatabaseLimits.for_migrations())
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
