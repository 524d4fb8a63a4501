"""`warehouse route`: the thesis's section-3.1 single-robot planner with priority-shaped rewards."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from warehouse.cli import UsageError, add_command, examples, help_value


def _route() -> Any:
    import warehouse.route

    return warehouse.route


help_value("route_episodes", lambda: _route().RouteConfig().episodes)
help_value("route_gamma", lambda: _route().RouteConfig().gamma)
help_value("route_explore", lambda: _route().RouteConfig().explore_every)
help_value("route_maps", lambda: ", ".join(_route().builtin_maps()))


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = add_command(
        sub, "route", "plan one robot's route over a known grid with priorities (thesis section 3.1)",
        description=(
            "Train the section-3.1 Q-learning planner (eight moves, the rewards of eqs. 3.1-3.5) toward\n"
            "GOAL and follow its policy from START. LAYOUT is a layout or MovingAI .map file ('#' and '@'\n"
            "are obstacles, the rest free), a built-in route map (map1 ... map4: the thesis's Maps 1-4)\n"
            "or a built-in layout name."
        ),
        epilog=examples("warehouse route map1 --goal 19,19 --priorities length=2,safety=1,energy=2 --out map1.png",
                        "warehouse route map3 --goal 24,24 --priorities length=2,energy=1.5 --json"),
    )
    p.add_argument("layout", metavar="LAYOUT", help="a map file or a built-in name (%(route_maps)s)")
    p.add_argument("--goal", required=True, metavar="ROW,COL", help="destination cell")
    p.add_argument("--start", metavar="ROW,COL",
                   help="start cell (default: the first free cell in reading order)")
    p.add_argument("--priorities", default="length=2,energy=1.5", metavar="length=K,safety=K,energy=K",
                   help="weights K_d, K_s, K_t of eqs. 3.1-3.3; names left out weigh 0")
    p.add_argument("--min-dist", type=float, default=3.0, help="MinDist of eq. 3.2, in cells")
    p.add_argument("--obstacles", type=int, default=10, help="N of eq. 3.2: how many closest obstacles count")
    p.add_argument("--episodes", type=int, help="training episodes (default: %(route_episodes)s)")
    p.add_argument("--gamma", type=float, help="discount factor (default: %(route_gamma)s)")
    p.add_argument("--explore-every", type=int,
                   help="exploring starts: a new random start every K episodes, 0: never (default: %(route_explore)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--out", metavar="FILE.png", help="write the policy-arrow picture with the path (default: no picture)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan, print the thesis's metrics, optionally draw the policy."""
    route = _route()
    defaults = route.RouteConfig()
    try:
        grid = route.load_map(args.layout)
        goal = route.parse_cell(args.goal, "--goal")
        start = route.parse_cell(args.start, "--start") if args.start else None
        priorities = route.parse_priorities(args.priorities, min_dist=args.min_dist, obstacles=args.obstacles)
        config = route.RouteConfig(
            episodes=defaults.episodes if args.episodes is None else args.episodes,
            gamma=defaults.gamma if args.gamma is None else args.gamma,
            explore_every=defaults.explore_every if args.explore_every is None else args.explore_every,
            seed=args.seed)
        result = route.plan_route(grid, goal, start, priorities, config)
    except route.RouteError as exc:
        raise UsageError(str(exc)) from None
    if args.out:
        route.draw([result], args.out)
    if args.json:
        print(json.dumps(result.summary()))
        return 0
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
              "large maps need several episodes per free cell", file=sys.stderr)
    if args.out:
        print(f"picture: {args.out}")
    return 0
