"""`warehouse route`: the thesis's section-3.1 single-robot planner with priority-shaped rewards."""

from __future__ import annotations

import argparse
import json
import sys

from warehouse.route import (
    RouteConfig,
    RouteError,
    builtin_maps,
    draw,
    load_map,
    parse_cell,
    parse_priorities,
    plan_route,
)

_DEFAULTS = RouteConfig()


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the `route` command."""
    p = sub.add_parser(
        "route",
        help="plan one robot's route over a known grid with priorities (thesis section 3.1)",
        description=(
            "Train the section-3.1 Q-learning planner (eight moves, rewards of eqs. 3.1-3.5) toward GOAL "
            "and follow its policy from START. LAYOUT is a layout or MovingAI .map file ('#'/'@' are "
            f"obstacles, the rest free), a built-in route map ({', '.join(builtin_maps())}) or a built-in "
            "layout name."
        ),
    )
    p.add_argument("layout", metavar="LAYOUT")
    p.add_argument("--goal", required=True, metavar="ROW,COL", help="destination cell")
    p.add_argument("--start", metavar="ROW,COL", help="start cell (default: the first free cell in reading order)")
    p.add_argument("--priorities", default="length=2,energy=1.5", metavar="length=K,safety=K,energy=K",
                   help="weights K_d, K_s, K_t of eqs. 3.1-3.3; names left out weigh 0 (default: %(default)s)")
    p.add_argument("--min-dist", type=float, default=3.0, help="MinDist of eq. 3.2, in cells (default: %(default)s)")
    p.add_argument("--obstacles", type=int, default=10,
                   help="N of eq. 3.2: closest obstacles counted (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=_DEFAULTS.episodes, help="training episodes (default: %(default)s)")
    p.add_argument("--gamma", type=float, default=_DEFAULTS.gamma, help="discount factor (default: %(default)s)")
    p.add_argument("--explore-every", type=int, default=_DEFAULTS.explore_every,
                   help="exploring starts: a new random start every K episodes, 0 = never (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    p.add_argument("--out", metavar="FILE.png", help="write the policy-arrow picture with the path")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan, print the thesis's metrics, optionally draw the policy."""
    try:
        grid = load_map(args.layout)
        goal = parse_cell(args.goal, "--goal")
        start = parse_cell(args.start, "--start") if args.start else None
        priorities = parse_priorities(args.priorities, min_dist=args.min_dist, obstacles=args.obstacles)
        config = RouteConfig(episodes=args.episodes, gamma=args.gamma, explore_every=args.explore_every,
                             seed=args.seed)
        result = plan_route(grid, goal, start, priorities, config)
    except RouteError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.out:
        draw([result], args.out)
    if args.json:
        print(json.dumps(result.summary()))
    else:
        p = result.priorities
        print(f"map {result.map_name}: {grid.height}x{grid.width}, start {result.start[0]},{result.start[1]}, "
              f"goal {result.goal[0]},{result.goal[1]}")
        print(f"priorities: length {p.length:g}, safety {p.safety:g}, energy {p.energy:g} "
              f"(MinDist {p.min_dist:g}, N {p.obstacles})")
        print(f"reached: {'yes' if result.reached else 'no'}; path length {result.path_length:.2f} cells, "
              f"{result.turns} turns, mean distance to the {p.obstacles} closest obstacles "
              f"{result.obstacle_distance:.2f} cells")
        print(f"the policy reaches the goal from {result.coverage:.1%} of the free cells; "
              f"planning took {result.seconds:.2f} s ({config.episodes} episodes)")
        if result.coverage < 1.0:
            print("hint: train longer (--episodes) for a policy that leads to the goal from every cell; "
                  "large maps need several episodes per free cell")
        if args.out:
            print(f"picture: {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run `route` on its own (``python -m warehouse.cli_route``)."""
    parser = argparse.ArgumentParser(prog="warehouse")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["route", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
