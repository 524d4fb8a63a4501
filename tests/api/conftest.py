"""API test fixtures: every test runs once on SQLite and once on a real PostgreSQL started here.

The PostgreSQL server is a throwaway cluster (initdb + pg_ctl on a free
loopback port, as the postgres user when the tests run as root). Each test
gets a fresh database cloned from a migrated template; each SQLite test a
fresh copy of a migrated file.
"""

from __future__ import annotations

import glob
import itertools
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

with warnings.catch_warnings():  # Starlette's notice about its httpx-based TestClient
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient
from sqlalchemy import create_engine, func, select, text

from api.app import create_app
from api.db import upgrade
from api.models import Base
from api.settings import Settings
from curricula.train import train_policy
from warehouse.layout import default_layout, parse_layout

TINY_SCHEDULE = (5, 5, 5, 5)
SMALL_LAYOUT = """
D...D
R...R
.#.#.
.G.G.
H...H
"""


# ---------------------------------------------------------------- PostgreSQL
def _pg_bin(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    candidates = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"), reverse=True)
    return candidates[0] if candidates else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ensure_pg_binaries() -> tuple[str, str]:
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if (initdb is None or pg_ctl is None) and os.geteuid() == 0:
        subprocess.run(["apt-get", "update"], check=False, capture_output=True)
        subprocess.run(["apt-get", "install", "-y", "postgresql"], check=True, capture_output=True,
                       env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"})
        initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if initdb is None or pg_ctl is None:
        pytest.fail("PostgreSQL server binaries (initdb, pg_ctl) not found on PATH or in /usr/lib/postgresql/*/bin; "
                    "install the postgresql package", pytrace=False)
    return initdb, pg_ctl


@pytest.fixture(scope="session")
def pg_server() -> Iterator[str]:
    """A running throwaway PostgreSQL; yields postgresql+psycopg://postgres@127.0.0.1:PORT (no database)."""
    initdb, pg_ctl = _ensure_pg_binaries()
    root = os.geteuid() == 0
    data = tempfile.mkdtemp(prefix="warehouse-pg-")
    if root:
        shutil.chown(data, "postgres", "postgres")
    prefix = ["runuser", "-u", "postgres", "--"] if root else []
    port = _free_port()
    subprocess.run([*prefix, initdb, "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8"], check=True, capture_output=True)
    opts = f"-p {port} -k {data} -c listen_addresses=127.0.0.1 -c fsync=off -c synchronous_commit=off -c full_page_writes=off -c max_connections=200"
    subprocess.run([*prefix, pg_ctl, "-D", data, "-o", opts, "-l", f"{data}/server.log", "-w", "start"], check=True, capture_output=True)
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:{port}"
    finally:
        subprocess.run([*prefix, pg_ctl, "-D", data, "-m", "fast", "-w", "stop"], check=False, capture_output=True)
        shutil.rmtree(data, ignore_errors=True)


def _admin(pg_url: str, sql: str) -> None:
    import psycopg

    dsn = pg_url.replace("postgresql+psycopg://", "postgresql://") + "/postgres"
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute(sql)  # type: ignore[arg-type]


_counter = itertools.count()


@pytest.fixture(scope="session")
def pg_template(pg_server: str) -> str:
    _admin(pg_server, "CREATE DATABASE wh_template")
    upgrade(f"{pg_server}/wh_template")
    return "wh_template"


@pytest.fixture(scope="session")
def sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sqlite-template") / "template.db"
    upgrade(f"sqlite:///{path}")
    return path


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh, migrated database: a copied SQLite file, or a PostgreSQL database cloned from the template."""
    if request.param == "sqlite":
        template: Path = request.getfixturevalue("sqlite_template")
        path = tmp_path / "warehouse.db"
        shutil.copy(template, path)
        yield f"sqlite:///{path}"
        return
    server: str = request.getfixturevalue("pg_server")
    tmpl: str = request.getfixturevalue("pg_template")
    name = f"wh_test_{os.getpid()}_{next(_counter)}"
    _admin(server, f"CREATE DATABASE {name} TEMPLATE {tmpl}")
    yield f"{server}/{name}"
    _admin(server, f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")


@pytest.fixture(params=["sqlite", "postgresql"])
def blank_db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database (no schema at all), to migrate step by step."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'blank.db'}"
        return
    server: str = request.getfixturevalue("pg_server")
    name = f"wh_blank_{os.getpid()}_{next(_counter)}"
    _admin(server, f"CREATE DATABASE {name}")
    yield f"{server}/{name}"
    _admin(server, f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")


@pytest.fixture
def settings(db_url: str) -> Settings:
    return Settings(database_url=db_url, tick_rate_hz=0.0, environment="test", lease_seconds=2.0, idle_tick_hz=20.0)


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture
def row_counts(db_url: str):  # type: ignore[no-untyped-def]
    """A function giving {table: rows} for every table, to check that a refused request wrote nothing."""

    def counts() -> dict[str, int]:
        engine = create_engine(db_url)
        try:
            with engine.connect() as conn:
                return {t.name: int(conn.scalar(select(func.count()).select_from(t)) or 0) for t in Base.metadata.sorted_tables}
        finally:
            engine.dispose()

    return counts


# ---------------------------------------------------------------- policies
@pytest.fixture(scope="session")
def policy_bytes() -> bytes:
    """A real, tiny policy for the default layout (training runs the real code path)."""
    policy, _ = train_policy(default_layout(), episodes=TINY_SCHEDULE, seed=0)
    return policy.to_bytes()


@pytest.fixture(scope="session")
def small_layout_text() -> str:
    return parse_layout(SMALL_LAYOUT).text


@pytest.fixture(scope="session")
def small_policy_bytes(small_layout_text: str) -> bytes:
    """A policy trained on another layout (to check mismatches)."""
    policy, _ = train_policy(parse_layout(small_layout_text), episodes=TINY_SCHEDULE, seed=1)
    return policy.to_bytes()


def _wait_until(predicate, timeout: float = 30.0, interval: float = 0.05):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        time.sleep(interval)


def _hold_writes(state, db_url: str, seconds: float) -> threading.Thread:  # type: ignore[no-untyped-def]
    """Another writer of this process holding up inserts into `tasks` for `seconds` (SQLite's write lock;
    a table lock on PostgreSQL). Returns once the lock is taken."""
    taken = threading.Event()

    def hold() -> None:
        with state.db.transaction() as s:
            if not db_url.startswith("sqlite"):
                s.execute(text("LOCK TABLE tasks IN EXCLUSIVE MODE"))
            s.execute(text("SELECT 1"))
            taken.set()
            time.sleep(seconds)

    t = threading.Thread(target=hold, daemon=True)
    t.start()
    assert taken.wait(5)
    return t


@pytest.fixture
def hold_writes():  # type: ignore[no-untyped-def]
    """`hold_writes(state, db_url, seconds)`: another writer holding the tasks table (see `_hold_writes`)."""
    return _hold_writes


@pytest.fixture
def wait_until():  # type: ignore[no-untyped-def]
    """Poll a predicate until it returns something truthy (which is returned), or fail."""
    return _wait_until


@pytest.fixture
def make_fleet(client: TestClient, policy_bytes: bytes):  # type: ignore[no-untyped-def]
    """Upload the tiny policy and start a fleet; returns the fleet JSON."""

    def make(robots: int = 3, humans: int = 2, **extra: object) -> dict[str, object]:
        r = client.post("/policies", files={"file": ("p.npz", policy_bytes)})
        assert r.status_code in (200, 201), r.text
        body = {"policy_id": r.json()["id"], "robots": robots, "humans": humans, "tick_rate_hz": 0, **extra}
        f = client.post("/fleets", json=body)
        assert f.status_code == 201, f.text
        fleet: dict[str, object] = f.json()
        return fleet

    return make
