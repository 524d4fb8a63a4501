"""``python -m warehouse.pogema benchmark pogema ...``: the benchmark command without the main CLI."""

from __future__ import annotations

import argparse
import sys

from warehouse.cli.benchmark import register


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m warehouse.pogema",
                                     description="The POGEMA lifelong MAPF benchmark (see `benchmark pogema -h`).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    register(sub)
    args = parser.parse_args(argv)
    try:
        rc: int = args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except ValueError as exc:  # bad option values (UsageError) and unreadable data files
        print(f"warehouse benchmark pogema: error: {exc}", file=sys.stderr)
        return 2
    return rc


if __name__ == "__main__":
    sys.exit(main())
