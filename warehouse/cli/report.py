"""`warehouse report`: rebuild docs/results.md and the results tables of README and docs from docs/results/."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from warehouse import report

    report.register(sub)


def run(args: argparse.Namespace) -> int:
    from warehouse import report

    return report.run(args)
