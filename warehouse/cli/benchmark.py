"""`warehouse benchmark`: benchmarks against published results (`warehouse benchmark pogema`)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from warehouse.pogema import cli

    cli.register(sub)


def run(args: argparse.Namespace) -> int:
    from warehouse.pogema import cli

    return cli.run(args)
