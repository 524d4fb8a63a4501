"""Leases: which service process runs which fleet and training run.

Every `lease_seconds / 3` the supervisor renews the leases of what this
process runs and takes over fleets and runs whose lease has expired (their
process died, even by kill -9) or that no process owns (released at a clean
shutdown). So after a restart everything that was live comes back, and
several processes can share one PostgreSQL without two of them ticking the
same fleet.

A takeover never waits on a row lock: the claim locks the fleet (or run) row
with `FOR NO KEY UPDATE SKIP LOCKED` (the lock its UPDATE takes; it does not conflict with the
key-share locks of task inserts referencing the fleet), so a row still locked by its owner's open
transaction (a process frozen inside its fleet write) is passed over and
claimed on a later pass, once PostgreSQL has ended that transaction
(`idle_in_transaction_session_timeout`) or the owner committed it. The old
owner's late writes are refused by the owner check of every fleet write.

A failing pass (the database unreachable, busy or its disk full) is logged
through the database's outage log (one line when the outage starts, one when
it ends) and otherwise at most once per kind every 30 s, with a count.
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy import or_, select, update

from api.db import Database, database_failure, utcnow
from api.logs import BUSY, RateLimitedLog
from api.models import FleetRow, TrainingRunRow
from api.services.fleet_runtime import FleetManager, is_transient
from api.services.training import ACTIVE, TrainingPool
from api.settings import Settings

log = logging.getLogger("api.supervisor")
LOG_EVERY_SECONDS = 30.0
"""A failing pass, or a fleet passed over because its row is locked, is logged at most once per kind this often."""


class Supervisor(threading.Thread):
    def __init__(self, db: Database, settings: Settings, owner: str, fleets: FleetManager, training: TrainingPool) -> None:
        super().__init__(name="lease-supervisor", daemon=True)
        self.db = db
        self.settings = settings
        self.owner = owner
        self.fleets = fleets
        self.training = training
        self.stop_event = threading.Event()
        self.interval = max(0.05, settings.lease_seconds / 3.0)
        self.limited = RateLimitedLog(log, every=LOG_EVERY_SECONDS)
        self._in_outage = False
        """A pass met the outage: the next pass that succeeds may end it (in the outage log)."""

    def run(self) -> None:
        while not self.stop_event.is_set():
            self.pass_logged()
            self.stop_event.wait(self.interval)

    def pass_logged(self) -> bool:
        """One pass; a failure is logged (see the module docstring) and the next pass tries again. True if it ran."""
        try:
            wrote = self.pass_once()
        except Exception as exc:  # the next pass tries again; a busy database is no reason to stop
            failure = database_failure(exc)
            if failure is None and not is_transient(exc):
                log.exception("lease pass failed")
                return False
            kind, reason = failure if failure is not None else (BUSY, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
            if kind != BUSY:
                self.db.outage.failed(kind, reason)
                self._in_outage = True
            self.limited.log(logging.WARNING, kind, "lease pass skipped (%s): %s", kind, reason)
            return False
        if self._in_outage:  # only an outage this supervisor met: a failure other threads saw is theirs to end
            self.db.outage.succeeded(wrote=wrote)
            self._in_outage = self.db.outage.ongoing
        return True

    def pass_once(self) -> bool:
        """Renew this process's leases, then claim what is claimable; returns whether it wrote anything."""
        now = utcnow()
        until = now + timedelta(seconds=self.settings.lease_seconds)
        self.fleets.forget_dead()
        local_fleets = self.fleets.local_ids()
        local_runs = self.training.local_ids()
        with self.db.transaction() as s:
            if local_fleets:
                s.execute(update(FleetRow).where(FleetRow.owner == self.owner, FleetRow.id.in_(local_fleets)).values(lease_until=until))
            if local_runs:
                s.execute(update(TrainingRunRow).where(TrainingRunRow.owner == self.owner, TrainingRunRow.id.in_(local_runs)).values(lease_until=until))
        wrote = bool(local_fleets or local_runs)
        claimable = or_(FleetRow.owner.is_(None), FleetRow.lease_until < now, FleetRow.owner == self.owner)
        with self.db.session(read_only=True) as s:
            fleet_ids = list(s.scalars(select(FleetRow.id).where(FleetRow.status == "running", claimable)))
        for fid in fleet_ids:
            if fid in local_fleets:
                continue
            # The row is claimed only if no other transaction holds its lock (SKIP LOCKED; SQLite has one writer anyway).
            free = (select(FleetRow.id).where(FleetRow.id == fid, FleetRow.status == "running", claimable)
                    .with_for_update(skip_locked=True, key_share=True))
            with self.db.transaction() as s:
                got = s.execute(update(FleetRow).where(FleetRow.id.in_(free)).values(owner=self.owner, lease_until=until))
            if getattr(got, "rowcount", 0) == 1:
                wrote = True
                log.info("fleet %s taken over by %s (its lease had expired or was released)", fid, self.owner, extra={"fleet_id": fid})
                self.fleets.start(fid)
            else:
                self.limited.log(logging.INFO, f"fleet {fid} locked",
                                 "fleet %s not taken over on this pass: its row is locked by another transaction (an owner frozen "
                                 "inside its write?) or another process claimed it first; trying again on the next pass", fid)
        run_claimable = or_(TrainingRunRow.owner.is_(None), TrainingRunRow.lease_until < now, TrainingRunRow.owner == self.owner)
        with self.db.session(read_only=True) as s:
            run_ids = list(s.scalars(select(TrainingRunRow.id).where(TrainingRunRow.status.in_(ACTIVE), run_claimable)))
        for rid in run_ids:
            if rid in local_runs:
                continue
            free_run = (select(TrainingRunRow.id).where(TrainingRunRow.id == rid, TrainingRunRow.status.in_(ACTIVE), run_claimable)
                        .with_for_update(skip_locked=True, key_share=True))
            with self.db.transaction() as s:
                got = s.execute(update(TrainingRunRow).where(TrainingRunRow.id.in_(free_run))
                                .values(owner=self.owner, lease_until=until, status="queued"))
            if getattr(got, "rowcount", 0) == 1:
                wrote = True
                log.info("training run %s taken over by %s", rid, self.owner, extra={"training_run_id": rid})
                self.training.submit(rid)
        return wrote

    def release_all(self) -> None:
        """At a clean shutdown: let any process (or our own restart) take everything over at once."""
        with self.db.transaction() as s:
            s.execute(update(FleetRow).where(FleetRow.owner == self.owner).values(owner=None, lease_until=None))
            s.execute(update(TrainingRunRow).where(TrainingRunRow.owner == self.owner).values(owner=None, lease_until=None))
