"""`python -m api [--host H] [--port P] [--database-url URL]`: run the service."""

from __future__ import annotations

import argparse
import sys

from api.server import serve
from api.startup import StartupError


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m api", description="Run the warehouse delivery service.")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--database-url", default=None, help="SQLAlchemy URL (default: WAREHOUSE_DATABASE_URL or sqlite:///./warehouse.db)")
    args = parser.parse_args(argv)
    try:
        serve(host=args.host, port=args.port, database_url=args.database_url)
    except StartupError as exc:
        sys.exit(f"python -m api: error: {exc}")


if __name__ == "__main__":
    main()
