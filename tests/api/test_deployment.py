"""docker-compose wiring, settings, and migrations from an installed package (no database fixture needed)."""

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from api.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


def test_compose_waits_for_a_healthy_database_and_sets_only_known_settings():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    db, api = compose["services"]["db"], compose["services"]["api"]
    assert db["image"].startswith("postgres:15")
    check = " ".join(db["healthcheck"]["test"])
    assert "pg_isready -h 127.0.0.1" in check  # over TCP, not the init-time Unix socket
    assert api["depends_on"]["db"]["condition"] == "service_healthy"
    assert api["build"] == "."
    env = api["environment"]
    # The password travels as its own variable (URL-encoded by the app), never inside a URL.
    assert "WAREHOUSE_DATABASE_URL" not in env
    assert env["WAREHOUSE_DB_HOST"] == "db" and str(env["WAREHOUSE_DB_PORT"]) == "5432"
    assert re.fullmatch(r"\$\{POSTGRES_PASSWORD:\?[^}]+\}", env["WAREHOUSE_DB_PASSWORD"]), "required, not defaulted"
    assert re.search(r"\$\{POSTGRES_PASSWORD:\?", str(db["environment"]["POSTGRES_PASSWORD"]))
    assert env["WAREHOUSE_DB_USER"] == db["environment"]["POSTGRES_USER"]
    assert env["WAREHOUSE_DB_NAME"] == db["environment"]["POSTGRES_DB"]
    fields = set(Settings.model_fields)
    for name in env:
        assert name.startswith("WAREHOUSE_"), name
        assert name.removeprefix("WAREHOUSE_").lower() in fields, f"{name} is not a Settings field"


def test_env_example_names_what_compose_requires_and_only_known_settings():
    text = (ROOT / ".env.example").read_text()
    names = set(re.findall(r"^#?\s*([A-Z][A-Z0-9_]*)=", text, re.M))
    compose_text = (ROOT / "docker-compose.yml").read_text()
    required = set(re.findall(r"\$\{([A-Z0-9_]+):\?", compose_text))
    assert required and required <= names, required - names
    fields = set(Settings.model_fields)
    for name in names:
        if name.startswith("WAREHOUSE_"):
            assert name.removeprefix("WAREHOUSE_").lower() in fields, name
    assert ".env" in (ROOT / ".gitignore").read_text().split()


def test_dockerfile_layers_user_and_data_volume():
    text = (ROOT / "Dockerfile").read_text()
    assert re.search(r"^FROM python:3\.11-slim", text, re.M)
    lines = [line for line in text.splitlines() if line and not line.startswith("#")]
    first_source = next(i for i, line in enumerate(lines) if re.match(r"COPY (--chown=\S+ )?(warehouse|api|curricula) ", line))
    deps = next(i for i, line in enumerate(lines) if "pip install -r" in line)
    assert deps < first_source, "dependencies are installed in a layer before the source is copied"
    assert any(re.match(r"COPY .*pyproject\.toml", line) for line in lines[:deps])
    assert "pip install --no-deps '.[postgres]'" in text
    assert re.search(r"^USER warehouse$", text, re.M) and "useradd" in text
    assert "chown warehouse:warehouse /app /data" in text
    assert all("--chown=warehouse:warehouse" in line for line in lines if line.startswith("COPY"))
    assert 'VOLUME ["/data"]' in text and "ENV WAREHOUSE_DATABASE_URL=sqlite:////data/warehouse.db" in text
    assert 'CMD ["warehouse", "serve", "--host", "0.0.0.0"]' in text
    # The requirement list the image installs is exactly pyproject's runtime + postgres dependencies.
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "p['dependencies'] + p['optional-dependencies']['postgres']" in text
    assert project["optional-dependencies"]["postgres"]


@pytest.mark.parametrize("password", ["p@ss:w/rd#1", "%41 plain", "a?b&c=d", "ünïcode"])
def test_database_url_from_parts_encodes_the_password(password):
    from sqlalchemy.engine import make_url

    s = Settings(db_host="db.internal", db_port=6543, db_user="wh", db_password=password, db_name="w1",
                 database_url="sqlite:///ignored.db")
    url = make_url(s.database_url)
    assert (url.drivername, url.username, url.password, url.host, url.port, url.database) == (
        "postgresql+psycopg", "wh", password, "db.internal", 6543, "w1")
    assert Settings().database_url.startswith("sqlite:///")  # without WAREHOUSE_DB_HOST nothing changes


@pytest.mark.postgres
def test_a_password_with_url_characters_connects_and_migrates(pg_server):
    """A role whose password holds @ : / # (trust auth here, so this checks the URL survives parsing:
    a mis-encoded password would move the host, port or database)."""
    import psycopg

    from api.db import upgrade
    from api.startup import wait_for_database

    password = "p@ss:w/rd#1"
    dsn = pg_server.replace("postgresql+psycopg://", "postgresql://") + "/postgres"
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute("DROP DATABASE IF EXISTS wh_parts")
        conn.execute("DROP ROLE IF EXISTS wh_parts")
        conn.execute(f"CREATE ROLE wh_parts LOGIN PASSWORD '{password}'")
        conn.execute("CREATE DATABASE wh_parts OWNER wh_parts")
    port = int(pg_server.rsplit(":", 1)[1])
    s = Settings(db_host="127.0.0.1", db_port=port, db_user="wh_parts", db_password=password, db_name="wh_parts")
    wait_for_database(s.database_url, attempts=1)
    upgrade(s.database_url)
    import sqlalchemy as sa

    engine = sa.create_engine(s.database_url)
    try:
        with engine.connect() as conn:
            assert conn.execute(sa.text("SELECT current_user, current_database()")).one() == ("wh_parts", "wh_parts")
        assert "tasks" in sa.inspect(engine).get_table_names()
    finally:
        engine.dispose()


def test_startup_retries_the_first_connection_then_gives_up_with_one_line():
    from api.startup import StartupError, wait_for_database

    retries = []
    with pytest.raises(StartupError) as exc:
        wait_for_database("postgresql+psycopg://u:hidden@127.0.0.1:9/x", attempts=3, delay=0.01,
                          on_retry=lambda n, why: retries.append(n))
    assert retries == [1, 2]
    message = str(exc.value)
    assert "after 3 attempts" in message and "hidden" not in message and "\n" not in message


def test_settings_come_from_the_environment(monkeypatch):
    monkeypatch.setenv("WAREHOUSE_DATABASE_URL", "sqlite:///./x.db")
    monkeypatch.setenv("WAREHOUSE_TICK_RATE_HZ", "0")
    monkeypatch.setenv("WAREHOUSE_MAX_ATTEMPTS", "5")
    s = Settings()
    assert s.database_url == "sqlite:///./x.db" and s.tick_rate_hz == 0 and s.max_attempts == 5
    assert Settings.model_fields["database_url"].default.startswith("sqlite:///")


def test_production_refuses_a_placeholder_api_key():
    with pytest.raises(ValidationError, match="api_key"):
        Settings(environment="production", api_key="changeme")
    with pytest.raises(ValidationError, match="api_key"):
        Settings(environment="production")
    assert Settings(environment="production", api_key="a-real-key-4f9a").api_key == "a-real-key-4f9a"


def test_nothing_connects_at_import_time(tmp_path):
    code = "import api.app, api.routes, api.services.training, api.server; from api.app import create_app; create_app()"
    env = {**os.environ, "WAREHOUSE_DATABASE_URL": f"sqlite:///{tmp_path}/never.db"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=tmp_path)
    assert not (tmp_path / "never.db").exists()


def test_migrations_run_from_an_installed_wheel(tmp_path):
    """Build the wheel, check the migration files are in it, and upgrade a database from the unpacked wheel alone."""
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"), str(ROOT)],
        check=True, capture_output=True,
    )
    wheel = next((tmp_path / "dist").glob("*.whl"))
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        zf.extractall(tmp_path / "site")
    assert "api/alembic.ini" in names and "api/migrations/env.py" in names and "api/migrations/script.py.mako" in names
    assert any(n.startswith("api/migrations/versions/") and n.endswith(".py") for n in names)
    db = tmp_path / "installed.db"
    code = (
        "import api, sqlalchemy as sa; from api.db import upgrade; "
        f"assert api.__file__.startswith({str(tmp_path / 'site')!r}), api.__file__; "
        f"upgrade('sqlite:///{db}'); "
        f"print(sorted(sa.inspect(sa.create_engine('sqlite:///{db}')).get_table_names()))"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "site")}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, cwd=tmp_path)
    tables = set(eval(out.stdout.strip().splitlines()[-1]))
    assert {"layouts", "policies", "training_runs", "fleets", "robots", "tasks", "task_events", "alembic_version"} <= tables
