"""`warehouse report`: rebuild docs/results.md and the results tables of README and docs from docs/results/."""

from __future__ import annotations

import argparse
from pathlib import Path

from warehouse.cli import add_command, examples


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = add_command(sub, "report", "rebuild docs/results.md and the README's results tables",
                    description="Rebuild docs/results.md and every generated results table of README.md and docs/ "
                                "from the raw files under docs/results/ (the same as `make results`).",
                    epilog=examples("warehouse report", "warehouse report --check   # exit 1 when a page is out of date"))
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 when a page is out of date")
    p.add_argument("--root", type=Path, default=None, help="the repository (default: this checkout)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from warehouse import report

    if args.root is None:
        args.root = report.ROOT
    return report.run(args)
