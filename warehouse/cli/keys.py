"""`warehouse keys create|list|revoke`: named API keys in the service's database.

Imports of the database layer wait until a command runs, so `warehouse --help` stays fast.
"""

from __future__ import annotations

import argparse
import sys

from warehouse.cli import Parser

EPILOG = """\
examples:
  warehouse keys create --name dashboard --role viewer     # prints the token once
  warehouse keys create --name robot-ops --role operator --database-url postgresql+psycopg://u:pw@db/warehouse
  warehouse keys list
  warehouse keys revoke dashboard

roles: viewer (reads and the live stream), operator (also tasks and fleets),
admin (also policies, layouts, training runs and keys). WAREHOUSE_API_KEY, when
set, is an admin key too. While no key exists and WAREHOUSE_API_KEY is unset the
service is open; the first key, created here (an open service refuses POST /keys),
switches authentication on.
"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add `keys` and its subcommands to the `warehouse` parser's subparsers."""
    k: Parser = sub.add_parser(
        "keys", help="create, list and revoke named API keys (viewer, operator, admin)",
        description=__doc__.split("\n\n")[0], epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ks = k.add_subparsers(dest="keys_command", required=True)
    url_help = "SQLAlchemy URL of the service's database (default: WAREHOUSE_DATABASE_URL, else sqlite:///./warehouse.db)"

    raw = argparse.RawDescriptionHelpFormatter
    c = ks.add_parser("create", help="create a key and print its token (shown only this once)", formatter_class=raw,
                      epilog="examples:\n  warehouse keys create --name dashboard --role viewer")
    c.add_argument("--name", required=True, help="a unique name: letters, digits, '.', '_' or '-'")
    c.add_argument("--role", required=True, choices=("viewer", "operator", "admin"), help="what the key may do")
    c.add_argument("--database-url", help=url_help)

    ls = ks.add_parser("list", help="the keys: name, role, the token's first characters, creation time",
                       formatter_class=raw, epilog="examples:\n  warehouse keys list")
    ls.add_argument("--database-url", help=url_help)

    r = ks.add_parser("revoke", help="delete a key: its token stops working (within WAREHOUSE_KEYS_REFRESH_SECONDS)",
                      formatter_class=raw, epilog="examples:\n  warehouse keys revoke dashboard")
    r.add_argument("name")
    r.add_argument("--database-url", help=url_help)
    k.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from api.db import Database, upgrade
    from api.errors import ServiceError
    from api.services import keys as service
    from api.settings import get_settings

    settings = get_settings()
    url = args.database_url or settings.database_url
    try:
        if settings.run_migrations:
            upgrade(url)  # a fresh database gets its tables, as the service would at start-up
        db = Database(url)
    except Exception as exc:  # noqa: BLE001 - one line naming the database, not a traceback
        print(f"warehouse keys: error: cannot open the database {_shown(url)}: {exc.__class__.__name__}: {exc}".splitlines()[0],
              file=sys.stderr)
        return 2
    try:
        with db.session() as session:
            if args.keys_command == "create":
                created = service.create_key(session, args.name, args.role)
                print(f"created key {created.name!r} with role {created.role}; its token (shown only now):", file=sys.stderr)
                print(created.token)
            elif args.keys_command == "list":
                rows = service.list_keys(session)
                if not rows:
                    print("no keys (the service is open unless WAREHOUSE_API_KEY is set)", file=sys.stderr)
                width = max([len(k.name) for k in rows] + [4])
                for k in rows:
                    print(f"{k.name:<{width}}  {k.role:<8}  {k.prefix}…  {k.created_at:%Y-%m-%d %H:%M:%S} UTC")
            else:
                service.revoke_key(session, args.name)
                print(f"revoked key {args.name!r}", file=sys.stderr)
    except ServiceError as exc:
        print(f"warehouse keys {args.keys_command}: error: {exc.detail}", file=sys.stderr)
        return 2
    finally:
        db.dispose()
    return 0


def _shown(url: str) -> str:
    """The URL with its password hidden."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - a malformed URL is shown as it is
        return url
