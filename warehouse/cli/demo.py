"""`warehouse demo` (and `make demo`): train (or reuse), serve, and run 10 deliveries through the client."""

from __future__ import annotations

import argparse

from warehouse.cli import UsageError, add_command, examples


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    d = add_command(sub, "demo", "train (or reuse), serve, and run 10 deliveries through the client",
                    epilog=examples("warehouse demo", "warehouse demo --policy policy.npz --out out/demo2"))
    d.add_argument("--policy", help="use this policy file instead of training (default: train or reuse OUT/policy.npz)")
    d.add_argument("--out", default="out/demo", help="output folder (its demo.db is replaced on every run, "
                   "refused while a `warehouse serve` runs on it)")
    d.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from warehouse.cli.serve import DatabaseInUse
    from warehouse.demo import main as demo_main

    try:
        return demo_main(policy_path=args.policy, out_dir=args.out)
    except DatabaseInUse as exc:
        raise UsageError(str(exc)) from None
