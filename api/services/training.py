"""Training runs: validated and stored by the API, trained in a worker process (spawn), progress in the database.

The worker writes its progress (stage, episode, moving success) every
`PROGRESS_SECONDS`, conditioned on this service process still owning the
run; it stops when a cancel is requested, when the lease moved to another
process, or when its parent process died. On success the policy is stored
like an uploaded one, and the run points at it.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from datetime import timedelta
from functools import partial

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from api.db import Database, utcnow
from api.errors import Conflict, Invalid, NotFound, TooMany, public_message
from api.models import LayoutRow, TrainingRunRow
from api.schemas import TrainingRunCreate
from api.services.layouts import default_layout_row, get_layout
from api.services.policies import store_policy
from api.services.priorities import stored_priorities
from api.settings import Settings
from curricula.manager import Progress
from curricula.stages import make_strategy
from curricula.train import train_policy
from warehouse.layout import parse_layout
from warehouse.route import Priorities

log = logging.getLogger("api.training")
PROGRESS_SECONDS = 0.25
ACTIVE = ("queued", "running")


def create_run(session: Session, body: TrainingRunCreate, settings: Settings, owner: str) -> TrainingRunRow:
    """Validate and store a queued run leased to this process. Commits."""
    layout = get_layout(session, body.layout_id) if body.layout_id is not None else default_layout_row(session)
    for i, n in enumerate(body.episodes or ()):
        if n > settings.max_training_episodes:
            raise Invalid(f"{n} episodes: a stage may have at most {settings.max_training_episodes} (WAREHOUSE_MAX_TRAINING_EPISODES)",
                          field=f"episodes.{i}")
    try:
        make_strategy(body.strategy, tuple(body.episodes) if body.episodes is not None else None)
    except ValueError as exc:
        text = str(exc)
        field, _, reason = text.partition(": ")
        raise Invalid(reason or text, field=field if reason else "episodes") from None
    if body.robots is not None and body.robots > max(layout.n_robot_starts, 1):
        raise Invalid(f"{body.robots} robots but the layout has {layout.n_robot_starts} robot start cells ('R')", field="robots")
    if body.humans is not None and body.humans > layout.n_human_starts:
        raise Invalid(f"{body.humans} humans but the layout has {layout.n_human_starts} human start cells ('H')", field="humans")
    active = session.scalar(select(func.count()).select_from(TrainingRunRow).where(TrainingRunRow.status.in_(ACTIVE))) or 0
    if active >= settings.max_queued_training_runs:
        raise TooMany(
            f"{active} training runs are queued or running, the most the service takes (WAREHOUSE_MAX_QUEUED_TRAINING_RUNS); "
            "retry when one has finished", field=None,
        )
    priorities = stored_priorities(body.priorities)
    now = utcnow()
    run = TrainingRunRow(
        layout_id=layout.id, strategy=body.strategy, episodes=body.episodes, seed=body.seed, robots=body.robots,
        humans=body.humans, priorities=priorities, status="queued", owner=owner, lease_until=now + timedelta(seconds=settings.lease_seconds),
        created_at=now, updated_at=now,
    )
    session.add(run)
    session.commit()
    return run


def list_runs(session: Session) -> list[TrainingRunRow]:
    return list(session.scalars(select(TrainingRunRow).order_by(TrainingRunRow.id)))


def get_run(session: Session, run_id: int) -> TrainingRunRow:
    run = session.get(TrainingRunRow, run_id)
    if run is None:
        raise NotFound(f"no training run with id {run_id}", field="run_id")
    return run


def cancel_run(session: Session, run_id: int) -> TrainingRunRow:
    """A queued run is cancelled at once; a running one when its worker next reports progress."""
    run = get_run(session, run_id)
    if run.status == "cancelled":
        return run
    if run.status not in ACTIVE:
        raise Conflict(f"training run {run_id} is already {run.status}", field="status")
    now = utcnow()
    session.execute(
        update(TrainingRunRow).where(TrainingRunRow.id == run_id, TrainingRunRow.status == "queued")
        .values(status="cancelled", cancel_requested=True, finished_at=now, updated_at=now)
        .execution_options(synchronize_session=False)
    )
    session.execute(
        update(TrainingRunRow).where(TrainingRunRow.id == run_id, TrainingRunRow.status == "running")
        .values(cancel_requested=True, updated_at=now)
        .execution_options(synchronize_session=False)
    )
    session.commit()
    session.refresh(run)
    return run


# ---------------------------------------------------------------- the pool
class TrainingPool:
    """Worker processes for this service process's runs; created on first use."""

    def __init__(self, settings: Settings, owner: str) -> None:
        self.settings = settings
        self.owner = owner
        self._executor: ProcessPoolExecutor | None = None
        self._futures: dict[int, Future[str]] = {}
        self._lock = threading.Lock()

    def submit(self, run_id: int) -> None:
        with self._lock:
            if run_id in self._futures and not self._futures[run_id].done():
                return
            if self._executor is None:
                self._executor = ProcessPoolExecutor(
                    max_workers=self.settings.training_workers, mp_context=multiprocessing.get_context("spawn"),
                    initializer=_watch_parent, initargs=(os.getpid(),),
                )
            fut = self._executor.submit(run_training, self.settings.database_url, run_id, self.owner, os.getpid())
            self._futures[run_id] = fut
        fut.add_done_callback(partial(self._done, run_id))

    def _done(self, run_id: int, fut: Future[str]) -> None:
        exc = fut.exception() if not fut.cancelled() else None
        if exc is not None:
            log.error("training run %s: worker failed: %s", run_id, exc)
        with self._lock:
            self._futures.pop(run_id, None)

    def local_ids(self) -> list[int]:
        with self._lock:
            return [rid for rid, f in self._futures.items() if not f.done()]

    def shutdown(self) -> None:
        with self._lock:
            executor, self._executor = self._executor, None
            self._futures.clear()
        if executor is not None:
            executor.shutdown(wait=False, cancel_futures=True)


# ---------------------------------------------------------------- the worker (runs in a child process)
def _watch_parent(parent_pid: int) -> None:
    """Worker initializer: end this process as soon as the service process that started it is gone."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


class _Abandon(Exception):
    """The run is no longer ours (lease moved, parent died): stop without writing a result."""


def run_training(database_url: str, run_id: int, owner: str, parent_pid: int) -> str:
    """Train one run to the end; returns its final status. Runs in a spawned worker process."""
    db = Database(database_url)
    try:
        with db.transaction() as s:
            run = s.get(TrainingRunRow, run_id)
            if run is None or run.status not in ACTIVE or run.owner != owner:
                return "skipped"
            if run.cancel_requested:
                _finish(s, run_id, owner, "cancelled")
                return "cancelled"
            layout_row = s.get(LayoutRow, run.layout_id)
            assert layout_row is not None
            now = utcnow()
            run.status, run.started_at, run.updated_at, run.attempts = "running", now, now, run.attempts + 1
            run.error = None
            layout = parse_layout(layout_row.text, name=layout_row.name)
            strategy, seed, robots, humans = run.strategy, run.seed, run.robots, run.humans
            priorities = Priorities.from_dict(run.priorities) if run.priorities is not None else None
            episodes = tuple(run.episodes) if run.episodes is not None else None
            layout_id = run.layout_id
        last = [0.0]
        cancelled = [False]
        latest: list[Progress | None] = [None]

        def on_progress(p: Progress) -> bool:
            if os.getppid() != parent_pid:
                raise _Abandon("the service process that started this run is gone")
            latest[0] = p  # written below at most every PROGRESS_SECONDS, and always at the end
            now_s = time.monotonic()
            if now_s - last[0] < PROGRESS_SECONDS:
                return cancelled[0]
            last[0] = now_s
            with db.transaction() as s2:
                result = s2.execute(
                    update(TrainingRunRow).where(TrainingRunRow.id == run_id, TrainingRunRow.owner == owner, TrainingRunRow.status == "running")
                    .values(
                        stage_index=p.stage_index, stage=p.stage, episode=p.episode, stage_episodes=p.episodes,
                        epsilon=float(p.epsilon), moving_success=float(p.moving_success),
                        updated_at=utcnow(),
                    )
                )
                if getattr(result, "rowcount", 1) != 1:
                    raise _Abandon("the run belongs to another process now")
                cancelled[0] = bool(s2.scalar(select(TrainingRunRow.cancel_requested).where(TrainingRunRow.id == run_id)))
            return cancelled[0]

        try:
            policy, result = train_policy(layout, strategy, episodes, seed=seed, robots=robots, humans=humans,
                                          on_progress=on_progress, priorities=priorities)
        except _Abandon as exc:
            log.warning("training run %s abandoned: %s", run_id, exc)
            return "abandoned"
        except Exception as exc:
            log.exception("training run %s failed", run_id)
            with db.transaction() as s:
                _finish(s, run_id, owner, "failed", error=public_message(exc), **_progress_values(latest[0]))
            return "failed"
        with db.transaction() as s:
            if result.cancelled:
                _finish(s, run_id, owner, "cancelled", **_progress_values(latest[0]))
                return "cancelled"
            data = policy.to_bytes()
            row, _ = store_policy(s, data, policy, f"run{run_id}-{strategy}-seed{seed}", training_run_id=run_id)
            if row.layout_id != layout_id:  # pragma: no cover - same text, same row
                log.warning("training run %s: policy layout %s differs from run layout %s", run_id, row.layout_id, layout_id)
            final = _progress_values(latest[0])
            if result.stages:  # the trained result itself is the truth for where the run ended
                last_stage = result.stages[-1]
                final.update(stage_index=len(result.stages) - 1, stage=int(last_stage.spec.stage),
                             episode=len(last_stage.success), stage_episodes=last_stage.spec.episodes,
                             moving_success=last_stage.final_success)
            _finish(s, run_id, owner, "succeeded", policy_id=row.id, **final)
        return "succeeded"
    finally:
        db.dispose()


def _progress_values(p: Progress | None) -> dict[str, object]:
    """The columns of the last progress report (the final state of the run, not the last one written)."""
    if p is None:
        return {}
    return {"stage_index": p.stage_index, "stage": p.stage, "episode": p.episode, "stage_episodes": p.episodes,
            "epsilon": float(p.epsilon), "moving_success": float(p.moving_success)}


def _finish(s: Session, run_id: int, owner: str, status: str, **values: object) -> None:
    now = utcnow()
    s.execute(
        update(TrainingRunRow).where(TrainingRunRow.id == run_id, TrainingRunRow.owner == owner)
        .values(status=status, finished_at=now, updated_at=now, **values)
    )
