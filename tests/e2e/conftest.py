"""End-to-end fixtures: a small but really trained policy, and the service as a uvicorn subprocess."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from api.server import ServerProcess, start_server_process
from curricula.train import train_policy

E2E_SCHEDULE = (100, 100, 100, 300)


@pytest.fixture(scope="session")
def trained_policy_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    policy, result = train_policy(strategy="tl-cl", episodes=E2E_SCHEDULE, seed=0)
    assert not result.cancelled
    path = tmp_path_factory.mktemp("policy") / "policy.npz"
    policy.save(path)
    return path


@pytest.fixture
def start_server(tmp_path: Path) -> Iterator:  # type: ignore[type-arg]
    """start_server(db_url=None, **env) -> ServerProcess on a free loopback port; all are stopped at the end."""
    started: list[ServerProcess] = []

    def start(db_url: str | None = None, **env: str) -> ServerProcess:
        url = db_url or f"sqlite:///{tmp_path}/e2e.db"
        server = start_server_process(
            url, env={"WAREHOUSE_TICK_RATE_HZ": "0", "WAREHOUSE_LOG_LEVEL": "warning", **env},
            log_path=tmp_path / f"server-{len(started)}.log",
        )
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()
