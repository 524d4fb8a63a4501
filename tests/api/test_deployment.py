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
    assert "pg_isready" in " ".join(db["healthcheck"]["test"])
    assert api["depends_on"]["db"]["condition"] == "service_healthy"
    assert api["build"] == "."
    env = api["environment"]
    url = env["WAREHOUSE_DATABASE_URL"]
    assert url.startswith("postgresql+psycopg://") and "@db:5432/" in url
    assert re.search(r"\$\{POSTGRES_PASSWORD:\?[^}]+\}", url), "the password must be required, not defaulted"
    assert re.search(r"\$\{POSTGRES_PASSWORD:\?", str(db["environment"]["POSTGRES_PASSWORD"]))
    fields = set(Settings.model_fields)
    for name in env:
        assert name.startswith("WAREHOUSE_"), name
        assert name.removeprefix("WAREHOUSE_").lower() in fields, f"{name} is not a Settings field"


def test_dockerfile_installs_postgres_extra_and_serves():
    text = (ROOT / "Dockerfile").read_text()
    assert re.search(r"^FROM python:3\.11-slim", text, re.M)
    assert "pip install '.[postgres]'" in text
    assert 'CMD ["warehouse", "serve", "--host", "0.0.0.0"]' in text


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
