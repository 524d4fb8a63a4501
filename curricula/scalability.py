"""The scalability experiment (thesis 4.6.4, Fig. 47): 2 to 7 robots deliver 10 objects; how long does it take?

For each robot count, method and repetition: train the method's policy on
the default warehouse with that many robots (or reuse the policy cached for
that configuration and seed), then run the fleet simulation the service runs
(`warehouse.fleet.FleetSim`) on 10 delivery tasks drawn from the
repetition's seed, all queued at tick 0, through the one world loop
(`warehouse.lifelong.run_deliveries`), and measure the ticks and wall
seconds until the last robot is back at its desk. Methods: ``cl``
(curriculum alone: cl-increasing, 900/1400/1800/1900 with the table
reused) and ``tl-cl`` (the same schedule with transfer), both served by the
``qtable`` planner (PIBT with Q-value preferences); ``tl-cl-greedy`` (the
tl-cl policy, greedy Q-moves behind the reservation safety layer: the
served planner before PIBT, for comparison); ``baseline`` (prioritised
space-time A*, no learning) and ``pibt`` (plain PIBT, shortest-distance
preferences, no learning). The same repetition can run through the REST
service (`via_service`; not ``tl-cl-greedy``, which the service does not run).
In process, each run also reports the route metrics (`warehouse.path_metrics`:
path length and turns per delivery, distance to the nearest human, robot-ticks
within MinDist of one, distance to the closest shelves); through the service
they are left empty.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from curricula.stages import THESIS_SCHEDULES
from curricula.train import train_policy
from warehouse.fleet import COMPLETED, FAILED, QUEUED, FleetSim, SimPlanner
from warehouse.layout import Layout, default_layout, with_robot_starts
from warehouse.lifelong import run_deliveries
from warehouse.path_metrics import METRIC_KEYS
from warehouse.policy import Policy, load_policy
from warehouse.qlearning import QLearningConfig

METHODS = ("cl", "tl-cl", "tl-cl-greedy", "baseline", "pibt", "gpibt", "wppl")
STRATEGY_OF = {"cl": "cl-increasing", "tl-cl": "tl-cl", "tl-cl-greedy": "tl-cl"}
POLICY_OF = {"tl-cl-greedy": "tl-cl"}
"""Methods that serve another method's policy (and share its cache file)."""
PLANNER_OF: dict[str, SimPlanner] = {"cl": "qtable", "tl-cl": "qtable", "tl-cl-greedy": "qtable-greedy",
                                     "baseline": "baseline", "pibt": "pibt", "gpibt": "gpibt",
                                     "wppl": "wppl"}
MAX_ATTEMPTS = 3


@dataclass(frozen=True)
class ScalabilityRun:
    robots: int
    method: str
    rep: int
    deliveries: int = 10
    humans: int = 2
    max_ticks: int = 5000
    episodes: tuple[int, ...] = THESIS_SCHEDULES["tl-cl"]
    hyperparameters: str = ""
    """JSON of the learner's configuration (part of the cache key)."""
    policy_dir: str = ""
    """Where trained policies are kept for reuse ('' = do not keep them)."""
    via_service: str = ""
    """Base URL of a running service to run the deliveries through ('' = in process)."""


@dataclass
class ScalabilityResult:
    robots: int
    method: str
    rep: int
    deliveries_requested: int
    deliveries_completed: int
    ticks: int
    """Ticks until every requested delivery was completed (or the limit)."""
    sim_seconds: float
    train_seconds: float
    collisions: int
    waits: int
    fallbacks: int
    requeued: int
    finished: bool
    path_length_mean: float | None = None
    """Cells moved per delivery (`warehouse.path_metrics`; None: not measured, or no delivery)."""
    turns_per_delivery: float | None = None
    human_distance_mean: float | None = None
    human_distance_min: float | None = None
    ticks_near_humans: int | None = None
    obstacle_distance_mean: float | None = None


ROUTE_COLUMNS = METRIC_KEYS
"""The route metrics' columns of a `ScalabilityResult` (and of `summarise`'s rows: their mean over the runs)."""


def scenario_layout(robots: int) -> Layout:
    """The default warehouse with `robots` robot start cells (see `with_robot_starts`)."""
    return with_robot_starts(default_layout(), robots)


def delivery_tasks(layout: Layout, n: int, rep: int) -> list[tuple[int, int]]:
    """`n` (desk, goal) pairs drawn from the repetition's seed (the same for every method)."""
    rng = np.random.default_rng([3, rep])
    return [(int(rng.integers(len(layout.desks))), int(rng.integers(len(layout.goals)))) for _ in range(n)]


def _policy(run: ScalabilityRun, layout: Layout) -> tuple[Policy | None, float]:
    if run.method not in STRATEGY_OF:
        return None, 0.0
    trained = POLICY_OF.get(run.method, run.method)
    path = Path(run.policy_dir) / f"{trained}-r{run.robots}-s{run.rep}.npz" if run.policy_dir else None
    if path is not None and path.exists():
        return load_policy(path, layout), 0.0
    hp = QLearningConfig(**json.loads(run.hyperparameters)) if run.hyperparameters else QLearningConfig()
    policy, result = train_policy(layout, STRATEGY_OF[run.method], run.episodes, seed=run.rep, robots=run.robots, hp=hp)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        policy.save(path)
    return policy, result.wall_seconds


def run_scalability(run: ScalabilityRun) -> ScalabilityResult:
    """One repetition: (train or reuse), then deliver."""
    if run.method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {run.method!r}")
    layout = scenario_layout(run.robots)
    policy, train_seconds = _policy(run, layout)
    tasks = delivery_tasks(layout, run.deliveries, run.rep)
    if run.via_service:
        return _via_service(run, layout, policy, tasks, train_seconds)
    sim = FleetSim.new(layout, policy, run.robots, run.humans, seed=run.rep, planner=PLANNER_OF[run.method])
    done = run_deliveries(sim, tasks, run.max_ticks, MAX_ATTEMPTS)
    return ScalabilityResult(
        robots=run.robots, method=run.method, rep=run.rep, deliveries_requested=done.requested,
        deliveries_completed=done.completed, ticks=done.ticks, sim_seconds=done.seconds,
        train_seconds=train_seconds, collisions=done.collisions, waits=done.waits, fallbacks=done.fallbacks,
        requeued=done.requeued, finished=done.finished, **{k: done.route.get(k) for k in ROUTE_COLUMNS},
    )


def _via_service(run: ScalabilityRun, layout: Layout, policy: Policy | None, tasks: list[tuple[int, int]],
                 train_seconds: float) -> ScalabilityResult:
    """The same repetition through the REST API with the Python client."""
    from warehouse.client import Client

    planner = PLANNER_OF[run.method]
    if planner == "qtable-greedy" or planner == "qtable-gpibt" or planner == "qtable-wppl":  # == each: mypy narrows
        raise ValueError(f"method {run.method!r}: the service does not run the {planner} planner")
    with Client(run.via_service) as client:
        layout_out = client.create_layout(layout.text, name=layout.name)
        policy_id = None
        if policy is not None:
            policy_id = client.upload_policy(policy.to_bytes(), name=f"{run.method}-r{run.robots}-s{run.rep}").id
        fleet = client.create_fleet(
            policy_id=policy_id, layout_id=layout_out.id, robots=run.robots, humans=run.humans, seed=run.rep,
            tick_rate_hz=0.0, planner=planner,
        )
        t0 = time.perf_counter()
        ids = [client.create_task(fleet_id=fleet.id, desk=d, goal=g).id for d, g in tasks]
        deadline = 600.0
        details = [client.wait(i, timeout=deadline) for i in ids]
        seconds = time.perf_counter() - t0
        state = client.get_fleet(fleet.id)
    if state.totals is None:
        raise RuntimeError(f"fleet {fleet.id}: the service returned no totals")
    completed = [d for d in details if d.status == COMPLETED]
    last_tick = max((e.tick for d in details for e in d.events), default=0)
    first_tick = min((e.tick for d in details for e in d.events), default=0)
    return ScalabilityResult(
        robots=run.robots, method=run.method, rep=run.rep, deliveries_requested=len(tasks),
        deliveries_completed=len(completed), ticks=last_tick - first_tick, sim_seconds=seconds,
        train_seconds=train_seconds, collisions=state.totals.collisions, waits=state.totals.waits,
        fallbacks=state.totals.fallbacks,
        requeued=sum(1 for d in details for e in d.events if e.status == QUEUED) - len(details),
        finished=len(completed) + sum(1 for d in details if d.status == FAILED) == len(details),
    )


def scalability_runs(robots: list[int], methods: list[str], reps: int, deliveries: int = 10,
                     policy_dir: str = "", via_service: str = "", scale: float = 1.0) -> list[ScalabilityRun]:
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"--methods: unknown method {m!r} (expected some of {', '.join(METHODS)})")
    hp = json.dumps(asdict(QLearningConfig()), sort_keys=True)
    sched = tuple(max(1, int(round(e * scale))) for e in THESIS_SCHEDULES["tl-cl"])
    return [ScalabilityRun(n, m, rep, deliveries, episodes=sched, hyperparameters=hp, policy_dir=policy_dir,
                           via_service=via_service)
            for n in robots for m in methods for rep in range(reps)]


def summarise(results: list[ScalabilityResult]) -> list[dict[str, Any]]:
    rows = []
    for n in sorted({r.robots for r in results}):
        for m in METHODS:
            group = [r for r in results if r.robots == n and r.method == m]
            if not group:
                continue
            ticks = np.array([r.ticks for r in group], dtype=float)
            rows.append({
                "robots": n, "method": m, "reps": len(group),
                "ticks_mean": float(ticks.mean()), "ticks_std": float(ticks.std(ddof=1)) if len(group) > 1 else 0.0,
                "ticks_median": float(np.median(ticks)), "ticks_q1": float(np.percentile(ticks, 25)),
                "ticks_q3": float(np.percentile(ticks, 75)),
                "ticks_min": int(ticks.min()), "ticks_max": int(ticks.max()),
                "completed": float(np.mean([r.deliveries_completed for r in group])),
                "requested": group[0].deliveries_requested,
                "per_100_ticks": float(np.mean([100.0 * r.deliveries_completed / max(r.ticks, 1) for r in group])),
                "collisions": int(sum(r.collisions for r in group)),
                "waits": float(np.mean([r.waits for r in group])),
                "fallbacks": float(np.mean([r.fallbacks for r in group])),
                "unfinished": sum(1 for r in group if not r.finished),
                "sim_seconds": float(np.mean([r.sim_seconds for r in group])),
                **{k: _mean([getattr(r, k) for r in group]) for k in ROUTE_COLUMNS},
            })
    return rows


def _mean(values: list[float | int | None]) -> float | None:
    """The mean of the measured values (None when none was)."""
    known = [float(v) for v in values if v is not None]
    return float(np.mean(known)) if known else None


ROUTE_HEADERS = ("path per delivery", "turns per delivery", "human distance (mean)", "human distance (min)",
                 "ticks near humans", "shelf distance")


def markdown(rows: list[dict[str, Any]]) -> str:
    """The summary table; the route metrics' columns only when some run measured them."""
    route = any(r.get(k) is not None for r in rows for k in ROUTE_COLUMNS)
    head = ("| robots | method | reps | ticks to finish (mean ± std) | median [IQR] | min–max | delivered "
            "| per 100 ticks | collisions | waits | fallback steps | unfinished | sim s |")
    rule = "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    if route:
        head += "".join(f" {h} |" for h in ROUTE_HEADERS)
        rule += "---|" * len(ROUTE_HEADERS)
    lines = [head, rule]
    for r in rows:
        line = (
            f"| {r['robots']} | {r['method']} | {r['reps']} | {r['ticks_mean']:.1f} ± {r['ticks_std']:.1f} | "
            f"{r['ticks_median']:.0f} [{r['ticks_q1']:.0f}–{r['ticks_q3']:.0f}] | "
            f"{r['ticks_min']}–{r['ticks_max']} | {r['completed']:.1f}/{r['requested']} | {r['per_100_ticks']:.2f} | "
            f"{r['collisions']} | {r['waits']:.1f} | {r['fallbacks']:.1f} | {r['unfinished']} | {r['sim_seconds']:.2f} |")
        if route:
            line += "".join(" – |" if r.get(k) is None else f" {r[k]:.2f} |" for k in ROUTE_COLUMNS)
        lines.append(line)
    return "\n".join(lines) + "\n"


def write_csv(path: Path, results: list[ScalabilityResult]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(asdict(results[0])))
        w.writeheader()
        for r in results:
            w.writerow(asdict(r))


def plot(path: Path, rows: list[dict[str, Any]]) -> None:
    """Fig. 47 style: the median ticks to finish per robot count and method, with the interquartile
    range (25th to 75th percentile) as a band; the spread never leaves the data's range, unlike
    mean ± std, which went below zero for skewed runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m, marker in zip(METHODS, "os^DvPX", strict=True):
        sel = [r for r in rows if r["method"] == m]
        if not sel:
            continue
        x = [r["robots"] for r in sel]
        median = np.array([r["ticks_median"] for r in sel])
        q1 = np.array([r["ticks_q1"] for r in sel])
        q3 = np.array([r["ticks_q3"] for r in sel])
        (line,) = ax.plot(x, median, marker=marker, label=f"{m} (median)")
        ax.fill_between(x, q1, q3, color=line.get_color(), alpha=0.18)
        ax.errorbar(x, median, yerr=[median - q1, q3 - median], fmt="none", ecolor=line.get_color(), capsize=3)
    ax.set_xlabel("robots")
    ax.set_ylabel("ticks to deliver all objects\n(median; band and bars: interquartile range)")
    ax.set_title("Scalability: deliveries on the default warehouse")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def read_csv(path: Path) -> list[ScalabilityResult]:
    """The results `write_csv` wrote (so a table or plot can be remade without rerunning)."""
    out = []
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            values: dict[str, Any] = {}
            for f in fields(ScalabilityResult):
                text = row.get(f.name)
                if f.name in ROUTE_COLUMNS:  # absent from older files, empty when not measured
                    if text:
                        values[f.name] = int(text) if f.name == "ticks_near_humans" else float(text)
                    continue
                if text is None:
                    raise ValueError(f"{path}: no column {f.name!r}")
                values[f.name] = (text == "True") if f.type in (bool, "bool") else \
                    float(text) if f.type in (float, "float") else int(text) if f.type in (int, "int") else text
            out.append(ScalabilityResult(**values))
    return out
