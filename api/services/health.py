"""Health: the database answers."""

from sqlalchemy import text
from sqlalchemy.orm import Session


def database_dialect(session: Session) -> str:
    """Run a trivial query; return the backend's name (sqlite, postgresql)."""
    session.execute(text("SELECT 1"))
    return session.get_bind().dialect.name
