"""Every planner behind one protocol: ``make_planner(name, free, seed=0, **options).step(positions, goals)``.

    from warehouse.planners import DEFAULT, make_planner
    planner = make_planner(DEFAULT, free)          # free: bool H x W array, True = traversable
    next_cells = planner.step(positions, goals)    # lists of (row, col), one per robot

`step` returns, per robot, its cell or a 4-neighbour on the floor, with no
vertex conflict and no swap conflict (`Planner`); an optional third argument
`blocked` lists cells nobody may enter this tick (humans). The registry
`PLANNERS` maps each name to its frozen options class (`PlannerSpec`); the
served fleet (`warehouse.fleet.FleetSim`), `warehouse evaluate --lifelong`,
the scalability study and the benchmarks all reach planners through it.

`DEFAULT` names the strongest lifelong planner that needs no trained policy
(how it was chosen: `warehouse.planners.registry`).
"""

from warehouse.planners.base import Planner, RobotProgress, StepReport, layout_from_free
from warehouse.planners.baseline import BaselineConfig, BaselinePlanner
from warehouse.planners.gpibt import GpibtConfig, GpibtPlanner
from warehouse.planners.greedy import GreedyConfig, GreedyPlanner
from warehouse.planners.pibt import PibtConfig, PibtPlanner, QTableConfig, QTablePlanner
from warehouse.planners.registry import DEFAULT, PLANNERS, PlannerSpec, build_planner, make_planner

__all__ = [
    "DEFAULT",
    "PLANNERS",
    "BaselineConfig",
    "BaselinePlanner",
    "GpibtConfig",
    "GpibtPlanner",
    "GreedyConfig",
    "GreedyPlanner",
    "PibtConfig",
    "PibtPlanner",
    "Planner",
    "PlannerSpec",
    "QTableConfig",
    "QTablePlanner",
    "RobotProgress",
    "StepReport",
    "build_planner",
    "layout_from_free",
    "make_planner",
]
