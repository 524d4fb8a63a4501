"""Leases: which service process runs which fleet and training run.

Every `lease_seconds / 3` the supervisor renews the leases of what this
process runs and takes over fleets and runs whose lease has expired (their
process died, even by kill -9) or that no process owns (released at a clean
shutdown). So after a restart everything that was live comes back, and
several processes can share one PostgreSQL without two of them ticking the
same fleet.
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy import or_, select, update

from api.db import Database, utcnow
from api.models import FleetRow, TrainingRunRow
from api.services.fleet_runtime import FleetManager, is_transient
from api.services.training import ACTIVE, TrainingPool
from api.settings import Settings

log = logging.getLogger("api.supervisor")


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

    def run(self) -> None:
        while not self.stop_event.is_set():
            try:
                self.pass_once()
            except Exception as exc:  # the next pass tries again; a busy database is no reason to stop
                if is_transient(exc):
                    log.warning("lease pass skipped: %s", exc)
                else:
                    log.exception("lease pass failed")
            self.stop_event.wait(self.interval)

    def pass_once(self) -> None:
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
        claimable = or_(FleetRow.owner.is_(None), FleetRow.lease_until < now, FleetRow.owner == self.owner)
        with self.db.transaction() as s:
            fleet_ids = list(s.scalars(select(FleetRow.id).where(FleetRow.status == "running", claimable)))
        for fid in fleet_ids:
            if fid in local_fleets:
                continue
            with self.db.transaction() as s:
                got = s.execute(
                    update(FleetRow)
                    .where(FleetRow.id == fid, or_(FleetRow.owner.is_(None), FleetRow.lease_until < now, FleetRow.owner == self.owner))
                    .values(owner=self.owner, lease_until=until)
                )
            if getattr(got, "rowcount", 0) == 1:
                log.info("fleet %s taken over by %s (its lease had expired or was released)", fid, self.owner, extra={"fleet_id": fid})
                self.fleets.start(fid)
        run_claimable = or_(TrainingRunRow.owner.is_(None), TrainingRunRow.lease_until < now, TrainingRunRow.owner == self.owner)
        with self.db.transaction() as s:
            run_ids = list(s.scalars(select(TrainingRunRow.id).where(TrainingRunRow.status.in_(ACTIVE), run_claimable)))
        for rid in run_ids:
            if rid in local_runs:
                continue
            with self.db.transaction() as s:
                got = s.execute(
                    update(TrainingRunRow)
                    .where(TrainingRunRow.id == rid, TrainingRunRow.status.in_(ACTIVE), run_claimable)
                    .values(owner=self.owner, lease_until=until, status="queued")
                )
            if getattr(got, "rowcount", 0) == 1:
                log.info("training run %s taken over by %s", rid, self.owner, extra={"training_run_id": rid})
                self.training.submit(rid)

    def release_all(self) -> None:
        """At a clean shutdown: let any process (or our own restart) take everything over at once."""
        with self.db.transaction() as s:
            s.execute(update(FleetRow).where(FleetRow.owner == self.owner).values(owner=None, lease_until=None))
            s.execute(update(TrainingRunRow).where(TrainingRunRow.owner == self.owner).values(owner=None, lease_until=None))
