"""`warehouse layout list|check|show|generate|convert`: the built-in layouts, layout files and MovingAI maps.

Wherever a layout is named, a built-in name (`warehouse layout list`) or a file is accepted:
`warehouse.layout.resolve_layout` decides which, for every command.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from warehouse.cli import UsageError, add_command, add_subcommands, check_writable, examples

if TYPE_CHECKING:
    from warehouse.layout import Layout


LAYOUT_HELP = """List the built-in layouts; check, show, generate and convert layouts.

Wherever a layout is accepted (train --layout, evaluate --layout, experiment
--layout, layout check/show/convert) it may be a built-in name (`warehouse
layout list`: default, pockets_21, ...) or a file.

Layout files are text, one character per cell: '.' floor, '#' shelf, 'D' desk,
'G' goal, 'R' robot start, 'H' human start ('; ' starts a comment line).

MovingAI .map files (the MAPF benchmark format: 'type octile', 'height N',
'width N', 'map', then rows of '.'/'G'/'S'/'E' free and '@'/'O'/'T'/'W' blocked)
hold only a floor plan, so desks, goals and start cells are placed by this rule:
only the largest connected free region is used; desks spread evenly over the
free cells of the first line on --desk-side (default left); robot i starts one
line inside, beside desk i mod desks; goals are drawn (numpy seed --seed) among
aisle cells beside a blocked cell at least 3 lines from the desk border; humans
likewise among the remaining free cells. A map that marks its own cells ('E'
where errands start, 'S' pick or delivery points, as the League of Robot
Runners' maps do) uses them: desks are its E cells, robots are drawn among the
other cells, goals are its S cells without a robot (--desks/--goals N: N of them,
spread evenly in reading order). `--layout FILE.map` of train and
evaluate uses this rule with its defaults (3 desks, 3 goals, 3 robots,
2 humans, seed 0); for other counts convert the map to a layout file first.
"""


_FILE_HELP = "a built-in layout (`warehouse layout list`), a layout file (.txt) or a MovingAI .map"


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    lay = add_command(sub, "layout", "list the built-in layouts; check, show, generate or convert layouts (text or MovingAI .map)",
              description=LAYOUT_HELP,
              epilog=examples("warehouse layout list", "warehouse layout show pockets_21", "warehouse layout check my.txt", "warehouse layout show ../shared/maps/warehouse-10-20-10-2-1.map",
                               "warehouse layout generate --width 41 --height 41 --robots 8 --out big.txt",
                               "warehouse layout convert big.txt --out big.map",
                               "warehouse layout convert ../shared/maps/warehouse-10-20-10-2-1.map --desks 10 --goals 50 "
                               "--out mapf.txt"))
    ls = add_subcommands(lay, "layout_command", "ACTION")
    ll = add_command(ls, "list", "the built-in layouts, one line each: name, size, robots, desks, goals, humans",
                     epilog=examples("warehouse layout list", "warehouse train --layout pockets_21 --out p.npz"))
    ll.set_defaults(func=run)
    lc = add_command(ls, "check", "validate a layout or .map; print its size and counts",
             epilog=examples("warehouse layout check my.txt"))
    lc.add_argument("file", metavar="NAME_OR_FILE", help=_FILE_HELP)
    _placement_options(lc)
    lc.set_defaults(func=run)
    lsh = add_command(ls, "show", "print a layout (a .map with its placed desks, goals and starts)",
              epilog=examples("warehouse layout show default", "warehouse layout show ../shared/maps/warehouse-10-20-10-2-1.map --desks 5"))
    lsh.add_argument("file", metavar="NAME_OR_FILE", help=_FILE_HELP)
    _placement_options(lsh)
    lsh.set_defaults(func=run)
    lg = add_command(ls, "generate", "a seeded warehouse (the parameters of warehouse.layout.generate_layout)",
             epilog=examples("warehouse layout generate --width 31 --height 31 --robots 5 --out w31.txt",
                              "warehouse layout generate --out w.map   # the floor plan as a MovingAI map"))
    lg.add_argument("--width", type=int, default=21, help="columns (at least 7)")
    lg.add_argument("--height", type=int, default=21, help="rows (at least 9)")
    lg.add_argument("--desks", type=int, default=3, help="desks along the top wall")
    lg.add_argument("--goals", type=int, default=3, help="goals beside randomly chosen shelves")
    lg.add_argument("--robots", type=int, default=3, help="robot start cells below the desks")
    lg.add_argument("--humans", type=int, default=2, help="human start cells on random floor")
    lg.add_argument("--shelf-length", type=int, default=5, help="cells per shelf unit")
    lg.add_argument("--seed", type=int, default=0, help="seed of the goal and human draw")
    lg.add_argument("--out", help="file to write, .txt or .map (default: print the layout)")
    lg.set_defaults(func=run)
    lv = add_command(ls, "convert", "a layout to a MovingAI .map, or a .map to a layout",
             epilog=examples("warehouse layout convert my.txt --out my.map",
                              "warehouse layout convert ../shared/maps/warehouse-10-20-10-2-1.map --robots 10 "
                              "--desks 10 --goals 40 --out mapf.txt"))
    lv.add_argument("file", metavar="NAME_OR_FILE", help="the layout to convert: a built-in name, a layout "
                    "file (.txt) or a .map")
    lv.add_argument("--out", required=True, help="the file to write (.map or .txt)")
    _placement_options(lv)
    lv.set_defaults(func=run)


def _placement_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("placement on a MovingAI .map (see `warehouse layout --help`)")
    g.add_argument("--desks", type=int, help="desks on the desk border, or spread over a marked map's E cells "
                   "(default: 3; a map with E cells: every E cell)")
    g.add_argument("--goals", type=int, help="goals, drawn among aisle cells beside shelves, or spread over a marked "
                   "map's S cells (default: 3; a map with S cells: every S cell without a robot)")
    g.add_argument("--robots", type=int, help="robot start cells, one step inside the desks; on a map with E cells "
                   "drawn among the cells that are not desks (default: one per desk)")
    g.add_argument("--humans", type=int, default=2, help="human start cells, drawn among free cells")
    g.add_argument("--seed", type=int, default=0, help="seed of the goal and human draw")
    g.add_argument("--desk-side", choices=("left", "right", "top", "bottom"), default="left",
                   help="the border the desks stand on")
    g.add_argument("--scen", help="a MovingAI .scen: robot starts and goals from its first lines (default: none)")


def _map_placement(args: argparse.Namespace) -> Any:
    from warehouse.movingai import MapPlacement

    return MapPlacement(desks=args.desks, goals=args.goals, robots=args.robots, humans=args.humans,
                        seed=args.seed, desk_side=args.desk_side)


def _read_any_layout(args: argparse.Namespace) -> Layout:
    """A built-in layout or a layout file (`warehouse.layout.resolve_layout`), or a MovingAI .map placed
    with the command's placement options."""
    from warehouse.layout import resolve_layout

    path = args.file
    if path.lower().endswith(".map"):
        from warehouse.movingai import load_map_layout

        return load_map_layout(path, _map_placement(args), scen=args.scen)
    if args.scen:
        raise UsageError("--scen: only with a .map file")
    return resolve_layout(path, flag="layout")


def _summary(layout: Layout) -> str:
    free = layout.n_cells - len(layout.shelves)
    return (f"{layout.name}: {layout.height} rows x {layout.width} columns, {len(layout.shelves)} shelf cells, "
            f"{free} free; {len(layout.desks)} desks, {len(layout.goals)} goals, "
            f"{len(layout.robot_starts)} robot starts, {len(layout.human_starts)} human starts; "
            f"sha256 {layout.sha256[:12]}")


def list_line(name: str, layout: Layout, width: int = 0) -> str:
    """One line of `warehouse layout list`."""
    size = f"{layout.height}x{layout.width}"
    return (f"{name:<{width}}  {size:<7}  {len(layout.robot_starts):>3} robots, {len(layout.desks):>2} desks, "
            f"{len(layout.goals):>2} goals, {len(layout.human_starts):>2} humans")


def run_list(args: argparse.Namespace) -> int:
    from warehouse.layout import builtin_layout, builtin_layouts

    names = builtin_layouts()
    width = max(map(len, names))
    for name in names:
        print(list_line(name, builtin_layout(name), width))
    return 0


def run_check(args: argparse.Namespace) -> int:
    layout = _read_any_layout(args)
    print(f"ok: {_summary(layout)}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from warehouse.layout import LEGEND

    layout = _read_any_layout(args)
    print(layout.text)
    print(_summary(layout))
    print("legend: " + ", ".join(f"{k} {v}" for k, v in LEGEND.items()))
    return 0


def _write_text(out: str | None, text: str) -> None:
    if out is None:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        return
    path = Path(out)
    check_writable(path)
    path.write_text(text if text.endswith("\n") else text + "\n", encoding="utf-8")


def run_generate(args: argparse.Namespace) -> int:
    from warehouse.layout import generate_layout

    layout = generate_layout(args.width, args.height, desks=args.desks, goals=args.goals, robots=args.robots,
                             humans=args.humans, shelf_length=args.shelf_length, seed=args.seed)
    if args.out and args.out.lower().endswith(".map"):
        from warehouse.movingai import layout_to_map

        _write_text(args.out, layout_to_map(layout))
    else:
        _write_text(args.out, layout.text)
    if args.out:
        print(f"wrote {args.out}: {_summary(layout)}")
    return 0


def run_convert(args: argparse.Namespace) -> int:
    from warehouse.movingai import layout_to_map

    src, dst = args.file, args.out
    to_map = dst.lower().endswith(".map")
    if src.lower().endswith(".map") == to_map:
        raise UsageError(f"convert: one side must be a .map file and the other a layout (.txt); got {src} -> {dst}")
    layout = _read_any_layout(args)
    if to_map:
        _write_text(dst, layout_to_map(layout))
        print(f"wrote {dst}: the floor plan of {_summary(layout)} "
              "(a .map keeps shelves only: desks, goals and start cells are not part of the format)")
    else:
        _write_text(dst, "; converted from " + src + " by `warehouse layout convert`\n" + layout.text)
        print(f"wrote {dst}: {_summary(layout)}")
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the subcommand `args.layout_command` names."""
    actions: dict[str, Callable[[argparse.Namespace], int]] = {"list": run_list, "check": run_check, "show": run_show, "generate": run_generate, "convert": run_convert}
    return actions[args.layout_command](args)
