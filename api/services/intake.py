"""Task intake in batches: a writer thread stores the tasks that arrive together in one transaction
(a group commit), a reader thread answers the task reads that arrive together from one snapshot (on
PostgreSQL a few of each, so that their round trips to the server overlap).

`POST /tasks` and `GET /tasks/{id}` are the service's hot path. Handing each of them to the request
threadpool costs two thread hops (the route, then FastAPI's response validation), and twenty threads
contending for the GIL and for SQLite's write lock cost more than the statements themselves. Here the
routes are `async def` and only wait: the database work happens in the two threads below, which drain
their queue in one go. A request is answered only after the transaction holding its task committed,
so a 201 still means "stored" (a crash loses no acknowledged task).

A batch that fails for a reason other than a busy database (an idempotency key that another process
stored meanwhile, a fleet deleted meanwhile) is stored again request by request, each in its own
transaction, so that one request's error never becomes another's. A busy SQLite write lock keeps
its rule: a request waits at most `lock_timeout` seconds for it from the moment it arrived, then gets
`DatabaseBusy` (503). A database that is unreachable, a lock or statement timeout (PostgreSQL) or a
full disk answers the batch's requests with that error (503, see `api.db.database_failure`) without a
traceback per batch; a batch that failed on a lock timeout is tried again request by request, so that
only the requests whose Idempotency-Key another transaction holds get the 503.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from api.db import Database, DatabaseBusy, database_failure
from api.logs import BUSY, DISK_FULL, UNREACHABLE, RateLimitedLog
from api.schemas import TaskCreate, TaskDetail, TaskOut
from api.services import tasks as service
from api.settings import Settings

if TYPE_CHECKING:
    import psycopg

    PgConnection = psycopg.Connection[Any]

log = logging.getLogger("api.intake")
_rate_limited = RateLimitedLog(log, every=30.0)

MAX_BATCH = 128
"""Requests stored (or read) in one transaction at most."""
POSTGRESQL_WRITERS, POSTGRESQL_READERS = 3, 2
"""Threads (each with its own connection at a time) that store and read tasks on PostgreSQL; one each on SQLite."""

Item = TypeVar("Item")
Result = TypeVar("Result")


@dataclass(slots=True)
class Pending(Generic[Item, Result]):
    """One request waiting for its batch: what to do, when it arrived, and where to send the answer."""

    item: Item
    future: asyncio.Future[Result]
    loop: asyncio.AbstractEventLoop
    arrived: float = field(default_factory=time.monotonic)


class BatchWorker(Generic[Item, Result]):
    """A thread that runs `run_batch` on every request queued meanwhile and answers each on its event loop.

    `run_batch(batch)` returns one result or exception per request, in order; it may leave some
    requests out of its answer (it returns fewer) to have them queued again at the front.
    """

    def __init__(
        self, name: str, run_batch: Callable[[list[Pending[Item, Result]]], Sequence[Result | BaseException]], threads: int = 1,
    ) -> None:
        self.name = name
        self._run_batch = run_batch
        self._queue: deque[Pending[Item, Result]] = deque()
        self._ready = threading.Condition(threading.Lock())
        self._idle = 0  # threads waiting for work and not yet woken
        self._stopping = False
        self._threads = [threading.Thread(target=self._run, name=f"{name}-{i}", daemon=True) for i in range(threads)]

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Answer what is queued, then end the threads."""
        with self._ready:
            self._stopping = True
            self._ready.notify_all()
        deadline = time.monotonic() + timeout
        for thread in self._threads:
            if thread.is_alive():
                thread.join(max(0.0, deadline - time.monotonic()))

    async def submit(self, item: Item) -> Result:
        """Queue `item` and wait for its result (raised if it is an exception)."""
        loop = asyncio.get_running_loop()
        pending: Pending[Item, Result] = Pending(item, loop.create_future(), loop)
        with self._ready:
            if self._stopping:
                raise RuntimeError(f"{self.name} has stopped")
            self._queue.append(pending)
            if self._idle:  # else a busy thread takes it with its next batch: no wake-up needed
                self._idle -= 1
                self._ready.notify()
        return await pending.future

    def _run(self) -> None:
        while True:
            with self._ready:
                while not self._queue:
                    if self._stopping:
                        return
                    self._idle += 1
                    self._ready.wait()
                batch = [self._queue.popleft() for _ in range(min(MAX_BATCH, len(self._queue)))]
            try:
                results = self._run_batch(batch)
            except BaseException as exc:  # noqa: BLE001 - every waiting request gets the error
                results = [exc] * len(batch)
            if len(results) < len(batch):
                with self._ready:
                    self._queue.extendleft(reversed(batch[len(results):]))
            self._answer(batch[: len(results)], results)

    @staticmethod
    def _answer(batch: list[Pending[Item, Result]], results: Sequence[Result | BaseException]) -> None:
        by_loop: dict[asyncio.AbstractEventLoop, list[tuple[asyncio.Future[Result], Result | BaseException]]] = {}
        for pending, result in zip(batch, results, strict=True):
            by_loop.setdefault(pending.loop, []).append((pending.future, result))
        for loop, answers in by_loop.items():  # one wake-up of each event loop per batch
            with contextlib.suppress(RuntimeError):  # that loop has closed: nobody is waiting any more
                loop.call_soon_threadsafe(_resolve, answers)


def _resolve(answers: list[tuple[asyncio.Future[Result], Result | BaseException]]) -> None:
    for future, result in answers:
        if future.done():  # the request was cancelled (its client went away); its task is stored all the same
            continue
        if isinstance(result, BaseException):
            future.set_exception(result)
        else:
            future.set_result(result)


class _OwnConnections:
    """On PostgreSQL, one psycopg connection (autocommit) per intake thread, kept open for the thread's
    statements of one text each (prepared on the server once per connection).

    From the pool, every batch cost a checkout with its liveness ping (a round trip of its own) and
    SQLAlchemy's per-statement work. A connection that broke (the server restarted, the network went) is
    replaced at the thread's next batch; the batch it failed is stored again one by one (pooled sessions).
    """

    def __init__(self, db: Database) -> None:
        self.db = db
        self.enabled = db.engine.dialect.name == "postgresql"
        self._local = threading.local()
        self._all: list[PgConnection] = []
        self._lock = threading.Lock()

    def get(self) -> PgConnection | None:
        """This thread's connection (opened now if it has none or its last one broke); None on SQLite."""
        if not self.enabled:
            return None
        conn: PgConnection | None = getattr(self._local, "conn", None)
        if conn is None or conn.closed or conn.broken:
            import psycopg

            if conn is not None:
                conn.close()
            args, kwargs = self.db.engine.dialect.create_connect_args(self.db.engine.url)
            # The same timeouts as the pool's connections (api.db.DatabaseLimits): no wait of these threads is unbounded.
            conn = psycopg.connect(*args, **{**kwargs, **self.db.pg_connect_args(), "autocommit": True})
            self.db.outage.succeeded(wrote=False)
            self._local.conn = conn
            with self._lock:
                self._all = [c for c in self._all if not c.closed] + [conn]
        return conn

    def close(self) -> None:
        with self._lock:
            for conn in self._all:
                conn.close()
            self._all = []


TaskRequest = tuple[TaskCreate, str | None]
"""A task to store and its Idempotency-Key."""
Stored = tuple[TaskOut, bool]
"""The task, and whether this request created it (False: an earlier request with the same key did)."""


class TaskIntake:
    """The writer and the reader of tasks for one app."""

    def __init__(self, db: Database, settings: Settings) -> None:
        self.db = db
        self.settings = settings
        self.lock_timeout = settings.db_lock_timeout_seconds
        # SQLite has one writer at a time anyway; PostgreSQL overlaps the round trips and commits of a few.
        writers, readers = (1, 1) if db.engine.dialect.name == "sqlite" else (POSTGRESQL_WRITERS, POSTGRESQL_READERS)
        self.writer: BatchWorker[TaskRequest, Stored] = BatchWorker("task-writer", self._store, writers)
        self.reader: BatchWorker[int, TaskDetail] = BatchWorker("task-reader", self._read, readers)
        self._connections = _OwnConnections(db)

    def start(self) -> None:
        self.writer.start()
        self.reader.start()
        self.db.start_checkpoints(self.settings.sqlite_checkpoint_seconds)

    def stop(self) -> None:
        self.writer.stop()
        self.reader.stop()
        self._connections.close()
        self.db.stop_checkpoints()

    async def create(self, body: TaskCreate, idempotency_key: str | None) -> Stored:
        return await self.writer.submit((body, idempotency_key))

    async def detail(self, task_id: int) -> TaskDetail:
        return await self.reader.submit(task_id)

    def _store(self, batch: list[Pending[TaskRequest, Stored]]) -> Sequence[Stored | BaseException]:
        # Wait for SQLite's write lock no longer than the request that arrived first may still wait.
        wait = self.lock_timeout - (time.monotonic() - batch[0].arrived)
        pg = None
        try:
            pg = self._connections.get()
            stored = service.store_tasks(self.db, [p.item for p in batch], self.settings, lock_timeout=max(wait, 0.001), pg=pg)
            self.db.outage.succeeded()
            return stored
        except DatabaseBusy as exc:
            now = time.monotonic()
            expired = [p for p in batch if now - p.arrived >= self.lock_timeout * 0.99]
            if not expired:  # nobody has waited long enough yet: try again
                return []
            # The first requests of the batch are the oldest: they are answered, the others go back to the queue.
            return [exc] * len(expired)
        except Exception as exc:  # nothing of the batch is stored (store_tasks raises only before its commit)
            failure = database_failure(exc)
            if failure is None:
                log.info("a batch of %d tasks failed; storing them one by one", len(batch), exc_info=True)
                return [self._store_one(*p.item) for p in batch]
            kind, reason = failure
            if kind in (UNREACHABLE, DISK_FULL):
                self.db.outage.failed(kind, reason)
            _rate_limited.log(logging.WARNING, kind, "a batch of %d tasks was not stored (%s): %s", len(batch), kind, reason)
            retry_one_by_one = (kind == BUSY and len(batch) > 1) or (kind == UNREACHABLE and pg is not None and pg.broken)
            if retry_one_by_one:  # only the requests that meet the lock again fail; a broken connection is replaced
                return [self._store_one(*p.item) for p in batch]
            return [exc] * len(batch)

    def _store_one(self, body: TaskCreate, idempotency_key: str | None) -> Stored | BaseException:
        try:
            return service.create_task(self.db, body, self.settings, idempotency_key)
        except Exception as exc:
            return exc

    def _read(self, batch: list[Pending[int, TaskDetail]]) -> Sequence[TaskDetail | BaseException]:
        try:
            pg = self._connections.get()
            try:
                details = service.task_details(self.db, [p.item for p in batch], pg=pg)
            except Exception as exc:
                if pg is None or not pg.broken:
                    raise
                # The connection broke (the server ended it): a read is safe to repeat, on a new connection.
                _rate_limited.log(logging.INFO, "broken connection", "an intake connection broke (%s); reading again on a new one", exc)
                details = service.task_details(self.db, [p.item for p in batch], pg=self._connections.get())
        except Exception as exc:
            failure = database_failure(exc)
            if failure is None:
                raise
            kind, reason = failure
            if kind == UNREACHABLE:
                self.db.outage.failed(kind, reason)
            _rate_limited.log(logging.WARNING, kind, "a batch of %d task reads failed (%s): %s", len(batch), kind, reason)
            raise
        self.db.outage.succeeded(wrote=False)
        return details


