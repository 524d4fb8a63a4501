"""Experiments: thesis Table 12 (every strategy over several seeds), with CSV, Markdown and learning curves.

Repetitions run on a local process pool; each is (strategy, configuration,
seed) → train, then evaluate greedily on 200 unseen episodes. A repetition
may name a layout other than the default (`table12_repetitions(layout=...)`):
it then carries the layout's text, trains with the schedule and step limit
`warehouse train --layout` would take on it (`curricula.train.default_schedule`,
`warehouse.limits.resolve_max_steps`) and records the layout and step limit
in its result.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from curricula.manager import MOVING_WINDOW
from curricula.stages import STRATEGY_NAMES, THESIS_SCHEDULES, THESIS_SUCCESS
from curricula.sweeps import Backend, run_sweep
from curricula.train import train_policy
from warehouse.evaluation import evaluate
from warehouse.layout import Layout, default_layout, parse_layout
from warehouse.qlearning import FAITHFUL, TUNED4, QLearningConfig
from warehouse.rules import GreedyRules

CONFIGS: dict[str, QLearningConfig] = {"tuned": QLearningConfig(), "tuned4": TUNED4, "faithful": FAITHFUL}
"""tuned: the default (with the wait action and the lifelong stage); tuned4: the same with the four
moves only and no lifelong stage (the tuned configuration before the wait); faithful: the literal thesis."""
ABLATIONS: dict[str, QLearningConfig] = {
    "tuned": QLearningConfig(),
    "tuned4": TUNED4,
    "shortest-path init": replace(QLearningConfig(), init="shortest-path", init_value=100.0),
    "dijkstra init (A.4, 50)": replace(QLearningConfig(), init="dijkstra", init_value=50.0),
    "without occupancy bits": replace(QLearningConfig(), encoding="cell-dest"),
    "without dynamic mask": replace(QLearningConfig(), dynamic_mask=False),
    "without no-reversal": replace(QLearningConfig(), no_reversal=False),
    "without any mask": replace(QLearningConfig(), action_mask=False, dynamic_mask=False, no_reversal=False),
    "faithful": FAITHFUL,
}
"""tl-cl with one choice of the tuned configuration undone at a time."""
CONFIGS.update({k: v for k, v in ABLATIONS.items() if k not in CONFIGS})
CONFIGS["without the lifelong stage"] = replace(QLearningConfig(), lifelong_episodes=0)
"""tuned with ``--lifelong-stage 0``: tuned without the lifelong stage it runs after stage 4 of every fleet."""


@dataclass(frozen=True)
class Repetition:
    strategy: str
    config: str
    seed: int
    episodes: tuple[int, ...]
    eval_episodes: int = 200
    hyperparameters: str = ""
    """JSON of the configuration's hyperparameters: part of the cache key, so an edited configuration is rerun."""
    layout: str = "default"
    """The layout's name, as reported."""
    layout_text: str = ""
    """The layout's canonical text ("": the built-in default layout); part of the cache key, so a
    repetition on another or an edited layout is rerun, and what a worker (or a Ray node) trains on."""


@dataclass
class RepetitionResult:
    strategy: str
    config: str
    seed: int
    schedule: str
    train_seconds: float
    agent_steps: int
    final_training_success: float
    success_rate: float
    episode_success_rate: float
    collision_rate: float
    truncation_rate: float
    mean_steps: float
    stage_ends: list[int]
    curve: list[float]
    layout: str = "default"
    max_steps: int = 0
    """The episode step limit of training and evaluation (from the map, as `warehouse train`)."""


def run_repetition(rep: Repetition) -> RepetitionResult:
    """Train one strategy with one configuration and seed, then evaluate it."""
    hp = QLearningConfig(**json.loads(rep.hyperparameters)) if rep.hyperparameters else CONFIGS[rep.config]
    layout = parse_layout(rep.layout_text, name=rep.layout) if rep.layout_text else default_layout()
    policy, result = train_policy(layout, strategy=rep.strategy, episodes=rep.episodes, seed=rep.seed, hp=hp)
    ev = evaluate(policy, episodes=rep.eval_episodes, seed=rep.seed,
                  rules=GreedyRules.off())  # the thesis's plain greedy play
    # The strategy's stages: a lifelong stage after them measures deliveries per 100 ticks, not success,
    # so it is left out of the learning curve and of the final training success.
    stages = [s for s in result.stages if not s.spec.lifelong]
    curve = np.concatenate([s.success for s in stages]) if stages else np.zeros(0)
    return RepetitionResult(
        strategy=rep.strategy, config=rep.config, seed=rep.seed,
        schedule=",".join(map(str, rep.episodes)), train_seconds=result.wall_seconds,
        agent_steps=result.agent_steps, final_training_success=stages[-1].final_success if stages else 0.0,
        success_rate=ev.success_rate, episode_success_rate=ev.episode_success_rate,
        collision_rate=ev.collision_rate, truncation_rate=ev.truncation_rate, mean_steps=ev.mean_steps,
        stage_ends=list(np.cumsum(rep.episodes).tolist()), curve=curve.tolist(),
        layout=rep.layout, max_steps=int(policy.metadata["max_steps"]),
    )


def run_all(
    reps: Iterable[Repetition],
    workers: int | None = None,
    on_done: Callable[[RepetitionResult], None] | None = None,
    *,
    backend: Backend = "process",
    cache_dir: str | Path | None = None,
) -> list[RepetitionResult]:
    """Run repetitions on a process pool (or Ray), cached in `cache_dir`; results in submission order."""
    return run_sweep(run_repetition, list(reps), RepetitionResult, backend=backend, workers=workers,
                     cache_dir=cache_dir, on_done=on_done)


def table12_repetitions(
    seeds: int,
    configs: Iterable[str] = ("tuned", "faithful"),
    scale: float = 1.0,
    strategies: Iterable[str] = STRATEGY_NAMES,
    layout: Layout | None = None,
) -> list[Repetition]:
    """Every strategy × configuration × seed, with the thesis schedules (optionally scaled down for smoke runs).

    `layout` None (or the default layout): the thesis schedules as they are. Another layout: every
    schedule is the one `warehouse train --layout` takes there (`default_schedule`: the thesis's
    times ``max(1, L / 47)``), then times `scale`; the step limit follows the map in training.
    """
    from curricula.train import default_schedule

    default = layout is None or layout.text == default_layout().text
    name = "default" if layout is None else layout.name
    text = "" if default or layout is None else layout.text
    reps: list[Repetition] = []
    for config in configs:
        if config not in CONFIGS:
            raise ValueError(f"config: unknown configuration {config!r} (expected one of {', '.join(CONFIGS)})")
        for strategy in strategies:
            base = (THESIS_SCHEDULES[strategy] if default or layout is None  # type: ignore[index]
                    else default_schedule(layout, strategy)[0].schedule)
            sched = tuple(max(1, int(round(e * scale))) for e in base)
            hp = json.dumps(asdict(CONFIGS[config]), sort_keys=True)
            reps.extend(Repetition(strategy, config, seed, sched, hyperparameters=hp, layout=name, layout_text=text)
                        for seed in range(seeds))
    return reps


def parse_configs(text: str) -> list[str]:
    """A comma-separated list of `CONFIGS` names (``both``: tuned and faithful; ``all``: tuned, tuned4 and
    faithful), in the order given.

    A name that itself holds a comma (``dijkstra init (A.4, 50)``) is recognised whole. Raises
    ValueError naming the unknown name and every known one.
    """
    aliases = {"both": ["tuned", "faithful"], "all": ["tuned", "tuned4", "faithful"]}
    known = {*aliases, *CONFIGS}
    parts = text.split(",")
    names: list[str] = []
    i = 0
    while i < len(parts):
        # The longest run of comma-separated pieces from here that is a known name, else one piece.
        j = next((j for j in range(len(parts), i, -1) if ",".join(parts[i:j]).strip() in known), i + 1)
        part = ",".join(parts[i:j]).strip()
        i = j
        if not part:
            continue
        if part not in known:
            raise ValueError(f"--config: unknown configuration {part!r} (expected a comma-separated list of "
                             f"{', '.join(repr(c) for c in [*aliases, *CONFIGS])})")
        for name in aliases.get(part, [part]):
            if name not in names:
                names.append(name)
    if not names:
        raise ValueError("--config: no configuration given")
    return names


def grid_repetitions(
    grid: dict[str, list[float]], seeds: int, strategy: str = "tl-cl", scale: float = 1.0
) -> list[Repetition]:
    """Every combination of the hyperparameter values in `grid` (appendix A.1 style), × seeds.

    Keys are `QLearningConfig` fields (e.g. ``alpha``, ``epsilon_end``,
    ``gamma``); each combination is named like ``alpha=0.1 epsilon_end=0.05``.
    """
    import itertools

    base = QLearningConfig()
    for key in grid:
        if not hasattr(base, key):
            raise ValueError(f"grid: {key!r} is not a hyperparameter (see QLearningConfig)")
    sched = tuple(max(1, int(round(e * scale))) for e in THESIS_SCHEDULES[strategy])  # type: ignore[index]
    reps: list[Repetition] = []
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        hp = replace(base, **{k: type(getattr(base, k))(v) for k, v in zip(keys, values, strict=True)})
        name = " ".join(f"{k}={v:g}" for k, v in zip(keys, values, strict=True))
        hp_json = json.dumps(asdict(hp), sort_keys=True)
        reps.extend(Repetition(strategy, name, seed, sched, hyperparameters=hp_json) for seed in range(seeds))
    return reps


def summarise(results: list[RepetitionResult]) -> list[dict[str, Any]]:
    """Mean and spread (sample std, min, max) of each (configuration, strategy)."""
    rows = []
    order = list(dict.fromkeys([*CONFIGS, *(r.config for r in results)]))
    names = [str(n) for n in STRATEGY_NAMES]
    keys = sorted({(r.config, r.strategy) for r in results}, key=lambda k: (order.index(k[0]), names.index(k[1])))
    for config, strategy in keys:
        group = [r for r in results if r.config == config and r.strategy == strategy]
        sr = np.array([r.success_rate for r in group])
        rows.append({
            "config": config, "strategy": strategy, "seeds": len(group), "schedule": group[0].schedule,
            "success_mean": float(sr.mean()), "success_std": float(sr.std(ddof=1)) if len(sr) > 1 else 0.0,
            "success_min": float(sr.min()), "success_max": float(sr.max()),
            "collision_rate": float(np.mean([r.collision_rate for r in group])),
            "truncation_rate": float(np.mean([r.truncation_rate for r in group])),
            "episode_success": float(np.mean([r.episode_success_rate for r in group])),
            "training_success": float(np.mean([r.final_training_success for r in group])),
            "train_seconds": float(np.mean([r.train_seconds for r in group])),
            "thesis": THESIS_SUCCESS.get(strategy),  # type: ignore[call-overload]
        })
    return rows


def ordering(rows: list[dict[str, Any]], config: str) -> list[str]:
    """Strategies of `config` from best to worst mean success."""
    sel = [r for r in rows if r["config"] == config]
    return [r["strategy"] for r in sorted(sel, key=lambda r: -r["success_mean"])]


def thesis_ordering() -> list[str]:
    return sorted(THESIS_SUCCESS, key=lambda s: -THESIS_SUCCESS[s])  # type: ignore[index]


def markdown_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| configuration | strategy | schedule | seeds | greedy success (mean ± std) | min–max | collisions "
        "| truncations | training success, last 10 ep. | thesis |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        thesis = f"{r['thesis']:.2f}" if r["thesis"] is not None else "–"
        lines.append(
            f"| {r['config']} | {r['strategy']} | {r['schedule']} | {r['seeds']} | "
            f"{r['success_mean']:.3f} ± {r['success_std']:.3f} | {r['success_min']:.2f}–{r['success_max']:.2f} | "
            f"{r['collision_rate']:.3f} | {r['truncation_rate']:.3f} | {r['training_success']:.2f} | {thesis} |"
        )
    out = "\n".join(lines) + "\n"
    if len({r["strategy"] for r in rows}) > 1:
        out += "\nThesis ordering: " + " > ".join(thesis_ordering()) + "\n"
        for config in dict.fromkeys(r["config"] for r in rows):
            out += f"Our ordering ({config}): " + " > ".join(ordering(rows, config)) + "\n"
    return out


def write_csv(path: Path, results: list[RepetitionResult]) -> None:
    """One row per repetition; the ``layout`` and ``max_steps`` columns only when a run is on another
    layout than the default (the default layout's CSV keeps its columns)."""
    skip = {"curve", "stage_ends"}
    if all(r.layout == "default" for r in results):
        skip |= {"layout", "max_steps"}
    fields = [k for k in asdict(results[0]) if k not in skip]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in results:
            d = asdict(r)
            w.writerow({k: d[k] for k in fields})


def moving_mean(x: np.ndarray, window: int = MOVING_WINDOW) -> np.ndarray:
    """Mean of the last `window` values at every point (shorter at the start)."""
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(0, idx - window)
    return np.asarray((c[idx] - c[lo]) / (idx - lo))


def plot_curves(path: Path, results: list[RepetitionResult], config: str) -> None:
    """Learning curves like thesis Figs. 46/48, one panel per strategy so that no curve hides another.

    Each panel: the mean over seeds of the moving success rate, the band between the lowest and
    highest seed, and a dashed vertical line at every stage boundary, labelled with the stage that
    begins there. All panels share the axes, so strategies compare at a glance.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    present = [st for st in STRATEGY_NAMES if any(r.config == config and r.strategy == st for r in results)]
    if not present:
        raise ValueError(f"config: no results for configuration {config!r}")
    cols = min(3, len(present))
    rows = -(-len(present) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), sharex=True, sharey=True,
                             squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, strategy in enumerate(present):
        ax = axes[k // cols][k % cols]
        group = [r for r in results if r.config == config and r.strategy == strategy]
        n = min(len(r.curve) for r in group)
        curves = np.array([moving_mean(np.array(r.curve[:n])) for r in group])
        mean = curves.mean(axis=0)
        x = np.arange(1, n + 1)
        colour = colours[k % len(colours)]
        ax.plot(x, mean, color=colour, linewidth=1.3, label=f"mean of {len(group)} seed(s)")
        if len(group) > 1:
            ax.fill_between(x, curves.min(axis=0), curves.max(axis=0), color=colour, alpha=0.18,
                            label="lowest to highest seed")
        for stage_no, end in enumerate(group[0].stage_ends[:-1], start=2):
            if end <= n:
                ax.axvline(end, color="0.35", linestyle="--", linewidth=0.9)
                ax.text(end, 1.0, f" stage {stage_no}", rotation=90, va="top", ha="left", fontsize=7,
                        color="0.25")
        ax.set_title(f"{strategy}  ({group[0].schedule})", fontsize=9)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if k % cols == 0:
            ax.set_ylabel(f"success (last {MOVING_WINDOW} ep.)", fontsize=8)
        if k // cols == rows - 1:
            ax.set_xlabel("training episode", fontsize=8)
        if k == 0:
            ax.legend(loc="lower right", fontsize=7)
    for k in range(len(present), rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    fig.suptitle(f"Training success by strategy ({config}); dashed lines: stage boundaries", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
