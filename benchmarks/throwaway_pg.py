"""A throwaway PostgreSQL cluster for the benchmarks (initdb + pg_ctl on a free loopback port, as tests/api/conftest.py does).

    with throwaway_postgres() as url:   # postgresql+psycopg://postgres@127.0.0.1:PORT/bench
        ...

Runs as the postgres user when started as root; the data directory is removed on exit.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager


def _pg_bin(name: str) -> str:
    found = shutil.which(name) or next(iter(sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"), reverse=True)), None)
    if found is None:
        raise SystemExit(f"PostgreSQL server binary {name!r} not found (install postgresql, or `make postgres`), or pass --database-url")
    return found


@contextmanager
def throwaway_postgres(database: str = "bench") -> Iterator[str]:
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    root = os.geteuid() == 0
    data = tempfile.mkdtemp(prefix="warehouse-bench-pg-")
    if root:
        shutil.chown(data, "postgres", "postgres")
    prefix = ["runuser", "-u", "postgres", "--"] if root else []
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    try:
        subprocess.run([*prefix, initdb, "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8"], check=True, capture_output=True)
        opts = f"-p {port} -k {data} -c listen_addresses=127.0.0.1 -c max_connections=200"
        subprocess.run([*prefix, pg_ctl, "-D", data, "-o", opts, "-l", f"{data}/server.log", "-w", "start"], check=True, capture_output=True)
        try:
            import psycopg

            with psycopg.connect(f"postgresql://postgres@127.0.0.1:{port}/postgres", autocommit=True) as conn:
                conn.execute(f"CREATE DATABASE {database}")  # type: ignore[arg-type]
            yield f"postgresql+psycopg://postgres@127.0.0.1:{port}/{database}"
        finally:
            subprocess.run([*prefix, pg_ctl, "-D", data, "-m", "fast", "-w", "stop"], check=False, capture_output=True)
    finally:
        shutil.rmtree(data, ignore_errors=True)
