"""The results tables of README.md and docs/, rebuilt from the studies' raw files in docs/results/.

Each study's folder under ``docs/results/`` holds its raw output (CSV files, or the printed log of a
benchmark that writes none) and a ``manifest.json`` naming the command, the commit, the date and the
machine load of the run. A page carries generated blocks between markers::

    <!-- results:NAME begin -->
    ...
    <!-- results:NAME end -->

and ``python -m warehouse.report`` (or ``make results``, or ``warehouse report``) rewrites every
block from the raw files; ``--check`` only reports the blocks that differ. ``docs/results.md`` is
written whole. Every table ends with the line naming its source, so a reader can re-run it.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import statistics
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST_KEYS = ("command", "commit", "date", "load")
PAGES = ("README.md", "docs/method.md", "docs/environment.md", "docs/hard_layouts.md", "docs/benchmarks.md",
         "docs/development.md", "docs/design-notes.md")
RESULTS_PAGE = "docs/results.md"
MARKER = re.compile(r"<!-- results:([a-z0-9_-]+) (begin|end) -->")


class ReportError(Exception):
    """A raw file, a manifest or a page is not what the generator needs; the message names it."""


# ----------------------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class Source:
    """One study's folder under docs/results/ and its manifest."""

    folder: Path
    rel: str
    manifest: dict[str, object]

    def line(self) -> str:
        m = self.manifest
        return (f"*Source: [`{self.rel}/`]({self.rel}/) — `{m['command']}` · commit `{m['commit']}` · "
                f"{m['date']} · load {m['load']}.*")


def source(root: Path, rel: str) -> Source:
    """The folder ``rel`` (relative to the repository) with its manifest, checked for every key."""
    folder = root / rel
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise ReportError(f"{path}: no manifest (needs {', '.join(MANIFEST_KEYS)})") from None
    except json.JSONDecodeError as exc:
        raise ReportError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(manifest, dict):
        raise ReportError(f"{path}: expected a JSON object")
    missing = [k for k in MANIFEST_KEYS if k not in manifest]
    if missing:
        raise ReportError(f"{path}: missing {', '.join(missing)}")
    return Source(folder, rel, manifest)


def read_csv(path: Path, columns: Sequence[str]) -> list[dict[str, str]]:
    """The rows of ``path``; a missing file or column is an error naming both."""
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            header = reader.fieldnames or []
    except FileNotFoundError:
        raise ReportError(f"{path}: no such file") from None
    missing = [c for c in columns if c not in header]
    if missing:
        raise ReportError(f"{path}: missing column(s) {', '.join(missing)}")
    if not rows:
        raise ReportError(f"{path}: no rows")
    return rows


def _float(row: dict[str, str], key: str, path: Path) -> float:
    try:
        return float(row[key])
    except ValueError:
        raise ReportError(f"{path}: column {key}: not a number: {row[key]!r}") from None


def _sd(values: Sequence[float]) -> float:
    return statistics.stdev(values) if len(values) > 1 else 0.0


def _mean(values: Sequence[float]) -> float:
    return math.fsum(values) / len(values)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], align: str | None = None) -> str:
    rule = align or "|".join("---" for _ in header)
    lines = ["| " + " | ".join(header) + " |", f"|{rule}|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------- Table 12

TABLE12 = "docs/results/table12"
ABLATION = "docs/results/ablation"
TABLE12_COLUMNS = ("strategy", "config", "seed", "schedule", "final_training_success", "success_rate",
                   "collision_rate", "truncation_rate")
STRATEGIES = ("tl-cl", "tl", "cl-homogeneous", "cl-increasing", "cl-decreasing", "rl")


def _thesis(root: Path) -> dict[str, float]:
    path = root / TABLE12 / "thesis.csv"
    return {r["strategy"]: _float(r, "success", path) for r in read_csv(path, ("strategy", "success"))}


def _groups(path: Path) -> list[dict[str, object]]:
    """One summary per (configuration, strategy) in the CSV's order: the experiment's own statistics
    (sample standard deviation over seeds, means of the rates)."""
    rows = read_csv(path, TABLE12_COLUMNS)
    keys = list(dict.fromkeys((r["config"], r["strategy"]) for r in rows))
    out: list[dict[str, object]] = []
    for config, strategy in keys:
        group = [r for r in rows if r["config"] == config and r["strategy"] == strategy]
        sr = [_float(r, "success_rate", path) for r in group]
        out.append({
            "config": config, "strategy": strategy, "schedule": group[0]["schedule"], "seeds": len(group),
            "mean": _mean(sr), "sd": _sd(sr), "min": min(sr), "max": max(sr),
            "collisions": _mean([_float(r, "collision_rate", path) for r in group]),
            "truncations": _mean([_float(r, "truncation_rate", path) for r in group]),
            "training": _mean([_float(r, "final_training_success", path) for r in group]),
        })
    return out


def _full_table(groups: list[dict[str, object]], thesis: dict[str, float]) -> str:
    rows = []
    for g in groups:
        t = thesis.get(str(g["strategy"]))
        rows.append([str(g["config"]), str(g["strategy"]), str(g["schedule"]), str(g["seeds"]),
                     f"{g['mean']:.3f} ± {g['sd']:.3f}", f"{g['min']:.2f}–{g['max']:.2f}",
                     f"{g['collisions']:.3f}", f"{g['truncations']:.3f}", f"{g['training']:.2f}",
                     f"{t:.2f}" if t is not None else "–"])
    return _table(["configuration", "strategy", "schedule", "seeds", "greedy success (mean ± sd)", "min–max",
                   "collisions", "truncations", "training success, last 10 ep.", "thesis"], rows)


def table12_full(root: Path) -> str:
    src = source(root, TABLE12)
    return _full_table(_groups(src.folder / "table12.csv"), _thesis(root)) + "\n\n" + src.line()


def table12_headline(root: Path) -> str:
    """One row per strategy: the thesis's figure beside each configuration's greedy success."""
    src = source(root, TABLE12)
    groups = _groups(src.folder / "table12.csv")
    thesis = _thesis(root)
    configs = list(dict.fromkeys(str(g["config"]) for g in groups))
    by = {(g["config"], g["strategy"]): g for g in groups}
    rows = []
    for s in STRATEGIES:
        cells = [f"`{s}`", f"{thesis[s]:.2f}" if s in thesis else "–"]
        for c in configs:
            g = by.get((c, s))
            cells.append(f"{g['mean']:.3f} ± {g['sd']:.3f}" if g else "–")
        rows.append(cells)
    return _table(["strategy", "thesis", *configs], rows) + "\n\n" + src.line()


def ablation(root: Path) -> str:
    src = source(root, ABLATION)
    return _full_table(_groups(src.folder / "ablation.csv"), _thesis(root)) + "\n\n" + src.line()


# ---------------------------------------------------------------------------------------- scalability

SCALABILITY = "docs/results/scalability"
SCAL_COLUMNS = ("robots", "method", "rep", "deliveries_requested", "deliveries_completed", "ticks", "collisions",
                "waits", "finished")


def _quantile(values: Sequence[float], q: float) -> float:
    """numpy's default (linear) percentile, the one the study prints."""
    xs = sorted(values)
    pos = (len(xs) - 1) * q
    lo = math.floor(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def _scalability(root: Path) -> tuple[Source, list[dict[str, object]]]:
    src = source(root, SCALABILITY)
    path = src.folder / "scalability.csv"
    rows = read_csv(path, SCAL_COLUMNS)
    out: list[dict[str, object]] = []
    for n, m in dict.fromkeys((int(r["robots"]), r["method"]) for r in rows):
        group = [r for r in rows if int(r["robots"]) == n and r["method"] == m]
        ticks = [_float(r, "ticks", path) for r in group]
        done = [_float(r, "deliveries_completed", path) for r in group]
        out.append({
            "robots": n, "method": m, "reps": len(group), "mean": _mean(ticks), "sd": _sd(ticks),
            "median": statistics.median(ticks), "q1": _quantile(ticks, 0.25), "q3": _quantile(ticks, 0.75),
            "per100": _mean([100.0 * d / max(t, 1.0) for d, t in zip(done, ticks, strict=True)]),
            "completed": _mean(done), "requested": group[0]["deliveries_requested"],
            "collisions": int(sum(_float(r, "collisions", path) for r in group)),
            "waits": _mean([_float(r, "waits", path) for r in group]),
            "unfinished": sum(1 for r in group if r["finished"] != "True"),
        })
    return src, out


def scalability_full(root: Path) -> str:
    src, groups = _scalability(root)
    rows = [[str(g["robots"]), str(g["method"]), str(g["reps"]), f"{g['mean']:.1f} ± {g['sd']:.1f}",
             f"{g['median']:.0f} [{g['q1']:.0f}–{g['q3']:.0f}]", f"{g['completed']:.1f}/{g['requested']}",
             f"{g['per100']:.2f}", str(g["collisions"]), f"{g['waits']:.1f}", str(g["unfinished"])]
            for g in groups]
    return _table(["robots", "method", "reps", "ticks to finish (mean ± sd)", "median [IQR]", "delivered",
                   "per 100 ticks", "collisions", "waits", "unfinished"], rows) + "\n\n" + src.line()


def scalability_headline(root: Path) -> str:
    """Ticks to deliver the objects (mean) per robot count, one column per method."""
    src, groups = _scalability(root)
    methods = list(dict.fromkeys(str(g["method"]) for g in groups))
    by = {(g["robots"], g["method"]): g for g in groups}
    rows = []
    for n in dict.fromkeys(int(str(g["robots"])) for g in groups):
        rows.append([str(n)] + [f"{by[(n, m)]['mean']:.1f}" if (n, m) in by else "–" for m in methods])
    collisions = sum(int(str(g["collisions"])) for g in groups)
    unfinished = sum(int(str(g["unfinished"])) for g in groups)
    runs = sum(int(str(g["reps"])) for g in groups)
    note = f"Collisions over all {runs} runs: {collisions}; runs left unfinished: {unfinished}."
    return (_table(["robots", *[f"`{m}`" for m in methods]], rows) + "\n\n" + note + "\n\n" + src.line())


# ------------------------------------------------------------------------------------------- layouts

LAYOUT_SETS = (("tuning", "docs/results/layouts/tuning"), ("held out", "docs/results/layouts/held_out"))
LAYOUT_COLUMNS = ("layout", "seed", "starts", "robots", "success_rate", "collision_rate")


def _layout_summary(path: Path) -> dict[tuple[str, str], dict[str, float]]:
    """(layout, starts) -> mean and min robot-level success over seeds, the largest collision rate."""
    rows = read_csv(path, LAYOUT_COLUMNS)
    out: dict[tuple[str, str], dict[str, float]] = {}
    for key in dict.fromkeys((r["layout"], r["starts"]) for r in rows):
        group = [r for r in rows if (r["layout"], r["starts"]) == key]
        sr = [_float(r, "success_rate", path) for r in group]
        out[key] = {"mean": _mean(sr), "min": min(sr), "seeds": len(group), "robots": _float(group[0], "robots", path),
                    "collisions": max(_float(r, "collision_rate", path) for r in group)}
    return out


def layouts(root: Path) -> str:
    rows = []
    lines = []
    for kind, rel in LAYOUT_SETS:
        src = source(root, rel)
        summary = _layout_summary(src.folder / "runs.csv")
        for name in dict.fromkeys(k[0] for k in summary):
            fixed, rand = summary.get((name, "fixed")), summary.get((name, "random"))
            first = fixed or rand
            assert first is not None
            cells = [f"`{name}`", kind, f"{first['robots']:.0f}"]
            for s in (fixed, rand):
                cells.append(f"{s['mean']:.3f} ({s['min']:.3f})" if s else "–")
            cells.append(f"{max(s['collisions'] for s in (fixed, rand) if s):.3f}")
            rows.append(cells)
        lines.append(src.line())
    return (_table(["layout", "kind", "robots", "success, fixed starts: mean (worst seed)", "random starts",
                    "collisions (worst seed)"], rows) + "\n\n" + "\n\n".join(lines))


def _compare(root: Path, sets: Sequence[tuple[str, str, str]], starts: str = "fixed") -> str:
    """Success mean (worst seed) per layout, one column per (label, folder, runs file)."""
    summaries = []
    lines = []
    for label, rel, name in sets:
        src = source(root, rel)
        summaries.append((label, _layout_summary(src.folder / name)))
        lines.append(src.line())
    names = list(dict.fromkeys(k[0] for _, s in summaries for k in s if k[1] == starts))
    rows = []
    for n in names:
        cells = [f"`{n}`"]
        for _, s in summaries:
            v = s.get((n, starts))
            cells.append(f"{v['mean']:.3f} ({v['min']:.3f})" if v else "–")
        rows.append(cells)
    header = ["layout", *[f"{label}: mean (worst seed)" for label, _ in summaries]]
    return _table(header, rows) + f"\n\n{starts.capitalize()} starts.\n\n" + "\n\n".join(dict.fromkeys(lines))


def note_hold_back(root: Path) -> str:
    return _compare(root, [("holding back off", "docs/results/hold_back", "runs_h0.csv"),
                           ("H = 3", "docs/results/hold_back", "runs_h3.csv")])


def note_wait_cost(root: Path) -> str:
    return _compare(root, [("fleet wait cost 10", "docs/results/comb_wait_cost/wait_cost_10", "runs_tune_comb_25.csv"),
                           ("wait cost 1", "docs/results/comb_wait_cost/wait_cost_1", "runs_tune_comb_25.csv")])


def note_turn_back(root: Path) -> str:
    return _compare(root, [("off", "docs/results/turn_back/off", "runs.csv"),
                           ("turning back", "docs/results/turn_back/on", "runs.csv")])


def note_held_out_rules(root: Path) -> str:
    return _compare(root, [("without holding back and the lifelong stage for every fleet",
                            "docs/results/held_out_before_rules", "runs.csv"),
                           ("with both", "docs/results/layouts/held_out", "runs.csv")])


def builtin_layouts_table(root: Path) -> str:
    """The built-in layouts' sizes, counts and step limits, computed from the layout files themselves
    (`warehouse.limits`: the longest start -> desk -> goal -> desk route L and the limit from it)."""
    from warehouse.layout import builtin_layouts, resolve_layout
    from warehouse.limits import default_max_steps, longest_route

    rows = []
    for name in builtin_layouts():
        lay = resolve_layout(name)
        free = {(r, c) for r in range(lay.height) for c in range(lay.width)} - set(lay.shelves)
        dead_ends = sum(1 for (r, c) in free
                        if sum((r + dr, c + dc) in free for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))) == 1)
        rows.append([f"`{name}`", f"{lay.height}×{lay.width}", str(len(lay.robot_starts)), str(len(lay.human_starts)),
                     str(len(lay.desks)), str(len(lay.goals)), f"{len(lay.shelves):,}", str(dead_ends),
                     str(longest_route(lay).steps),
                     f"{default_max_steps(lay)} / {default_max_steps(lay, starts='random')}"])
    return _table(["layout", "size", "robots", "humans", "desks", "goals", "shelf cells", "dead-end cells",
                   "longest route L", "step limit, fixed / random starts"], rows)


# ------------------------------------------------------------------------------------------- lifelong

LIFELONG_SETS = (("big_64, 50 robots", "docs/results/lifelong/big_64"),
                 ("movingai_warehouse_100, 100 robots", "docs/results/lifelong/movingai_warehouse_100"))
LIFELONG_COLUMNS = ("planner", "seed", "ticks", "deliveries_per_100", "collisions", "requeued", "ms_per_tick")
PLANNER_NAMES = {"qtable": "`qtable`", "pibt": "plain PIBT", "pibt@10": "`pibt@10`", "baseline": "space-time A*",
                 "gpibt": "`gpibt` (guided PIBT)", "wppl": "`wppl` (windowed guided PIBT + LNS)"}


def _lifelong(root: Path) -> tuple[list[str], list[tuple[str, dict[str, dict[str, float]]]], list[str]]:
    sets = []
    lines = []
    planners: list[str] = []
    for label, rel in LIFELONG_SETS:
        src = source(root, rel)
        path = src.folder / "fleet_lifelong.csv"
        rows = read_csv(path, LIFELONG_COLUMNS)
        by: dict[str, dict[str, float]] = {}
        for p in dict.fromkeys(r["planner"] for r in rows):
            group = [r for r in rows if r["planner"] == p]
            by[p] = {"per100": _mean([_float(r, "deliveries_per_100", path) for r in group]),
                     "ms": _mean([_float(r, "ms_per_tick", path) for r in group]),
                     "collisions": sum(_float(r, "collisions", path) for r in group),
                     "seeds": len(group), "ticks": _float(group[0], "ticks", path)}
            planners = list(dict.fromkeys([*planners, p]))
        sets.append((label, by))
        lines.append(src.line())
    return planners, sets, lines


def lifelong(root: Path) -> str:
    """Deliveries per 100 ticks with the queue kept full (ms of planning per tick in brackets)."""
    planners, sets, lines = _lifelong(root)
    rows = []
    for label, by in sets:
        any_row = next(iter(by.values()))
        cells = [f"{label}, {any_row['ticks']:.0f} ticks, {any_row['seeds']:.0f} seeds"]
        for p in planners:
            v = by.get(p)
            cells.append(f"{v['per100']:.2f} ({v['ms']:.2f} ms)" if v else "–")
        cells.append(f"{sum(v['collisions'] for v in by.values()):.0f}")
        rows.append(cells)
    header = ["set-up", *[PLANNER_NAMES.get(p, f"`{p}`") for p in planners], "collisions"]
    return _table(header, rows) + "\n\n" + "\n\n".join(lines)


# ---------------------------------------------------------------------------------------------- peers

PEERS = "docs/results/peers"
PEER_RATIO = re.compile(r"^\s+(ParallelEnv(?: flat)?)\s+(\S+)\s+vs POGEMA:\s+([\d.]+)x \[([^\]]*)\]")
PEER_ROW = re.compile(r"^(pogema \S+|ours ParallelEnv(?: flat)?) (\S+)\s+\S+\s+(\d+)\s+[\d,]+\s+[\d,]+\s+([\d,]+)")


def peers(root: Path) -> str:
    """Agent-steps per second of POGEMA and of our PettingZoo env, and the ratio (median of the rounds),
    parsed from benchmarks/peers.py's printed output (it writes no CSV)."""
    src = source(root, PEERS)
    path = src.folder / "peers.log"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ReportError(f"{path}: no such file") from None
    speed: dict[tuple[str, str], str] = {}
    ratio: dict[tuple[str, str], str] = {}
    agents: dict[str, str] = {}
    for line in text.splitlines():
        if m := PEER_ROW.match(line):
            who = "pogema" if m.group(1).startswith("pogema") else m.group(1).removeprefix("ours ")
            speed[(who, m.group(2))] = m.group(4)
            agents[m.group(2)] = m.group(3)
        elif m := PEER_RATIO.match(line):
            rounds = [float(x) for x in m.group(4).split(",") if x.strip()]
            spread = f" ({min(rounds):.2f}–{max(rounds):.2f})" if rounds else ""
            ratio[(m.group(1), m.group(2))] = f"{float(m.group(3)):.2f}×{spread}"
    configs = [c for c in agents if ("pogema", c) in speed]
    if not configs or not ratio:
        raise ReportError(f"{path}: no POGEMA rows or ratios found (is it benchmarks/peers.py's output?)")
    rows = []
    for c in configs:
        rows.append([c.replace("x", "×", 1).split("-")[0] + f", {agents[c]} agents", speed[("pogema", c)],
                     speed.get(("ParallelEnv", c), "–"), ratio.get(("ParallelEnv", c), "–"),
                     speed.get(("ParallelEnv flat", c), "–"), ratio.get(("ParallelEnv flat", c), "–")])
    header = ["map", "POGEMA agent-steps/s", "ours, Dict observations", "ratio (rounds)", "ours, flat observations",
              "ratio (rounds)"]
    return _table(header, rows, "---|---:|---:|---:|---:|---:") + "\n\n" + src.line()


# -------------------------------------------------------------------------------------------- timings

TIMED = (("`warehouse train` right after an install (compiles the kernels once)", "docs/results/first_train"),
         ("`warehouse train` (tl-cl, thesis schedule, default layout)", "docs/results/train"),
         ("`warehouse demo` (train, evaluate, render, serve 10 deliveries)", "docs/results/demo"),
         ("`warehouse demo` again (the policy is reused)", "docs/results/demo_again"),
         ("`warehouse experiment table12 --seeds 5 --config all` (6 strategies × 3 configurations × 5 seeds)",
          TABLE12),
         ("`warehouse experiment ablation --seeds 5` (9 configurations × 5 seeds)", ABLATION),
         ("`warehouse experiment scalability --robots 2-7 --reps 15` with `gpibt` among its methods "
          "(6 robot counts × 5 methods × 15 repetitions; the manifest's first command)", SCALABILITY),
         ("`python -m benchmarks.peers --reps 5` (the first run, building the peers' venvs)", PEERS))
"""The runs of the README's timing table; a folder that is missing is left out of the table, so a
timing is only ever shown from a run that was recorded."""


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.1f} s" if seconds < 10 else f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min"


def timings(root: Path) -> str:
    rows = []
    for label, rel in TIMED:
        if not (root / rel).exists():
            continue
        src = source(root, rel)
        wall = src.manifest.get("wall_seconds")
        if not isinstance(wall, (int, float)):
            raise ReportError(f"{src.folder / 'manifest.json'}: wall_seconds missing or not a number")
        rows.append([label, _duration(float(wall)), str(src.manifest["load"]),
                     f"[`{src.rel.removeprefix('docs/results/')}/`]({src.rel}/), commit `{src.manifest['commit']}`"])
    if not rows:
        raise ReportError("no timed run found: " + ", ".join(rel for _, rel in TIMED))
    return _table(["command", "wall time", "load (start–end)", "run"], rows)


# ------------------------------------------------------------------------------------- route priorities

ROUTE = "docs/results/route"
ROUTE_COLUMNS = ("map", "priorities", "k_d", "k_s", "k_t", "reached", "path_length", "obstacle_distance", "turns",
                 "coverage", "seconds")


def route_priorities(root: Path) -> str:
    """The section-3.1 planner on Maps 1-4 with the priority sets of thesis 4.1.1."""
    src = source(root, ROUTE)
    path = src.folder / "route_priorities.csv"
    rows = []
    for row in read_csv(path, ROUTE_COLUMNS):
        rows.append([
            row["map"], f"{row['priorities']} (K_d {row['k_d']}, K_s {row['k_s']}, K_t {row['k_t']})",
            "yes" if row["reached"] == "True" else "no", f"{_float(row, 'path_length', path):.2f}",
            f"{_float(row, 'obstacle_distance', path):.2f}", row["turns"],
            f"{_float(row, 'coverage', path):.0%}", f"{_float(row, 'seconds', path):.2f}",
        ])
    header = ("map", "priorities", "reached", "path length", "distance to the 10 closest obstacles", "turns",
              "cells the policy leads home from", "planning s")
    return _table(header, rows, "---|---|:-:|--:|--:|--:|--:|--:") + "\n\n" + src.line() + "\n"


# ------------------------------------------------------------------------------------ priority trade-off

PRIORITY_TRADEOFF = ("docs/results/priority_tradeoff", "docs/results/priority_tradeoff/movingai",
                     "docs/results/priority_tradeoff/clearance", "docs/results/priority_tradeoff/gpibt",
                     "docs/results/priority_tradeoff/gpibt_clearance", "docs/results/priority_tradeoff/qtable",
                     "docs/results/priority_tradeoff/qtable_movingai", "docs/results/priority_tradeoff/qtable_clearance",
                     "docs/results/priority_tradeoff/baseline", "docs/results/priority_tradeoff/baseline_movingai",
                     "docs/results/priority_tradeoff/detour", "docs/results/priority_tradeoff/gpibt_detour",
                     "docs/results/priority_tradeoff/qtable_detour")
"""The study's runs: `pibt` (the first, required), its MovingAI run and its ``length+clearance`` set, then `gpibt`,
`qtable` and `baseline` and their extra runs, then the ``length+detour`` set with `pibt`, `gpibt` and `qtable`
(each optional: a folder without a manifest is left out)."""
PRIORITY_SAFETY_SETS = ("length+safety", "length+clearance", "length+detour")
"""The sets measured against the safety goal (each against ``length``)."""
PRIORITY_COLUMNS = ("layout", "set", "k_d", "k_s", "k_t", "seed", "planner", "deliveries_per_100", "path_length_mean",
                    "turns_per_delivery", "human_distance_mean", "human_distance_min", "ticks_near_humans")
_PRIORITY_FIGURES = ("deliveries_per_100", "path_length_mean", "turns_per_delivery", "human_distance_mean",
                     "human_distance_min", "ticks_near_humans")


def _priority_means(rows: list[dict[str, str]], path: Path) -> dict[tuple[str, str, str], dict[str, float]]:
    """Per (layout, planner, set): the mean over seeds of each figure (minimum for the minimum distance)."""
    groups: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["layout"], r["planner"], r["set"]), []).append(r)
    out: dict[tuple[str, str, str], dict[str, float]] = {}
    for key, group in groups.items():
        figures: dict[str, float] = {"seeds": float(len(group)), "k_d": _float(group[0], "k_d", path),
                                     "k_s": _float(group[0], "k_s", path), "k_t": _float(group[0], "k_t", path)}
        for name in _PRIORITY_FIGURES:
            values = [_float(r, name, path) for r in group if r[name] not in ("", "None")]
            if not values:
                figures[name] = math.nan
            else:
                figures[name] = min(values) if name == "human_distance_min" else statistics.fmean(values)
        out[key] = figures
    return out


def _change(new: float, old: float) -> str:
    return "–" if not (math.isfinite(new) and math.isfinite(old)) or old == 0 else f"{100.0 * (new - old) / old:+.0f} %"


PRIORITY_REFERENCE = "docs/results/priority_tradeoff/reference"
REFERENCE_COLUMNS = ("layout", "planner", "set", "seed", "deliveries_per_100", "human_distance_mean",
                     "free_human_distance_mean", "endpoints_human_distance_mean")


def priority_reference(root: Path) -> str:
    """Per layout, planner and set: the robots' mean distance to the nearest human beside every free cell's and
    the desks' and goals', over the same ticks (means over the seeds)."""
    src = source(root, PRIORITY_REFERENCE)
    path = src.folder / "reference.csv"
    groups: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for r in read_csv(path, REFERENCE_COLUMNS):
        groups.setdefault((r["layout"], r["planner"], r["set"]), []).append(r)
    body = []
    for (layout, planner, label), group in groups.items():
        robots, free, ends = (statistics.fmean(_float(r, k, path) for r in group) for k in
                              ("human_distance_mean", "free_human_distance_mean", "endpoints_human_distance_mean"))
        body.append([f"`{layout}`", f"`{planner}`", label, str(len(group)),
                     f"{statistics.fmean(_float(r, 'deliveries_per_100', path) for r in group):.2f}",
                     f"{robots:.2f}", f"{free:.2f}", f"{ends:.2f}", f"{robots / free:.2f}×",
                     f"{1.3 * robots:.2f}" if label == "length" else "–"])
    header = ("layout", "planner", "set", "seeds", "deliveries per 100 ticks", "robots' mean distance to the nearest "
              "human", "every free cell's", "the desks' and goals'", "robots ÷ free cells", "+30 % would be")
    return _table(header, body, "---|---|---|--:|--:|--:|--:|--:|--:|--:") + "\n\n" + src.line() + "\n"


PRIORITY_BOUND = ("docs/results/priority_tradeoff/bound", "docs/results/priority_tradeoff/bound_baseline")
"""The ceiling study's runs (`experiments.human_distance_bound`): `pibt` and `gpibt`, then `baseline` (optional)."""
BOUND_KEPT = ("1", "0.9", "0.8", "0.5")
BOUND_COLUMNS = ("layout", "planner", "seed", "trips", "human_distance_mean", "kept_at_goal",
                 *(f"ceiling_kept_{k}" for k in BOUND_KEPT), "without_foresight_kept_0.9")


def priority_bound(root: Path) -> str:
    """Per layout and planner: the `length` fleet's mean distance to the nearest human, the safety goal, and the
    ceiling of the same trips with every person's walk known, at shares of the throughput kept (seed means)."""
    body, lines = [], []
    for rel in PRIORITY_BOUND:
        if rel != PRIORITY_BOUND[0] and not (root / rel / "manifest.json").is_file():
            continue
        src = source(root, rel)
        path = src.folder / "bound.csv"
        groups: dict[tuple[str, str], list[dict[str, str]]] = {}
        for r in read_csv(path, BOUND_COLUMNS):
            groups.setdefault((r["layout"], r["planner"]), []).append(r)
        for (layout, planner), group in groups.items():
            fleet = statistics.fmean(_float(r, "human_distance_mean", path) for r in group)
            ceilings = [statistics.fmean(_float(r, f"ceiling_kept_{k}", path) for r in group) for k in BOUND_KEPT]
            fits = sum(_float(r, "kept_at_goal", path) >= 0.9 for r in group)
            alone = statistics.fmean(_float(r, "without_foresight_kept_0.9", path) for r in group)
            body.append([f"`{layout}`", f"`{planner}`", str(len(group)),
                         f"{statistics.fmean(_float(r, 'trips', path) for r in group):.0f}", f"{fleet:.2f}",
                         f"{1.3 * fleet:.2f}", *(f"{c:.2f}" for c in ceilings),
                         "yes" if ceilings[1] >= 1.3 * fleet else "no", f"{fits} of {len(group)}",
                         f"{alone:.2f} ({_change(alone, fleet)})"])
        lines.append(src.line())
    header = ("layout", "planner", "seeds", "trips per run", "fleet's mean distance to the nearest human (`length`)",
              "+30 %", "ceiling, throughput kept", "at 90 %", "at 80 %", "at 50 %", "+30 % within the ceiling at 90 %",
              "seeds where it is", "without foresight, at 90 %")
    return (_table(header, body, "---|---|--:|--:|--:|--:|--:|--:|--:|--:|:-:|--:|--:") + "\n\n" + "\n\n".join(lines)
            + "\n")


def priority_tradeoff(root: Path) -> str:
    """The priority sets of training, per layout: throughput and route figures, and the goals' changes."""
    rows: list[dict[str, str]] = []
    lines = []
    for rel in PRIORITY_TRADEOFF:
        if rel != PRIORITY_TRADEOFF[0] and not (root / rel / "manifest.json").is_file():
            continue  # the MovingAI map's run and the trained planner's are optional
        src = source(root, rel)
        path = src.folder / "priority_tradeoff.csv"
        rows += read_csv(path, PRIORITY_COLUMNS)
        lines.append(src.line())
    means = _priority_means(rows, root / PRIORITY_TRADEOFF[0] / "priority_tradeoff.csv")
    body = []
    for (layout, planner, label), f in means.items():
        body.append([f"`{layout}`", f"`{planner}`", f"{label} (K_d {f['k_d']:g}, K_s {f['k_s']:g}, K_t {f['k_t']:g})",
                     f"{f['seeds']:.0f}", f"{f['deliveries_per_100']:.2f}", f"{f['path_length_mean']:.1f}",
                     f"{f['turns_per_delivery']:.1f}", f"{f['human_distance_mean']:.2f}",
                     f"{f['human_distance_min']:.2f}", f"{f['ticks_near_humans']:.0f}"])
    table = _table(["layout", "planner", "set", "seeds", "deliveries per 100 ticks", "path length per delivery",
                    "turns per delivery", "distance to nearest human: mean", "min", "robot-ticks within MinDist"],
                   body, "---|---|---|--:|--:|--:|--:|--:|--:|--:")
    safety_goals, energy_goals = [], []
    for layout, planner in dict.fromkeys(k[:2] for k in means):
        base = means.get((layout, planner, "length"))
        if base is None:
            continue
        for label in PRIORITY_SAFETY_SETS:
            safe = means.get((layout, planner, label))
            if safe is None:
                continue
            ratio = safe["ticks_near_humans"] / base["ticks_near_humans"] if base["ticks_near_humans"] else math.nan
            distance = _relative(safe["human_distance_mean"], base["human_distance_mean"])
            throughput = _relative(safe["deliveries_per_100"], base["deliveries_per_100"])
            met = sum((distance >= 0.30, ratio <= 0.50, throughput >= -0.10))
            safety_goals.append([f"`{layout}`", f"`{planner}`", label,
                                 _change(safe["human_distance_mean"], base["human_distance_mean"]),
                                 f"{ratio:.2f}x" if math.isfinite(ratio) else "–",
                                 _change(safe["deliveries_per_100"], base["deliveries_per_100"]), f"{met} of 3"])
        energy = means.get((layout, planner, "length+energy"))
        if energy is not None:
            energy_goals.append([f"`{layout}`", f"`{planner}`",
                                 _change(energy["turns_per_delivery"], base["turns_per_delivery"]),
                                 _change(energy["path_length_mean"], base["path_length_mean"])])
    safety_table = _table(["layout", "planner", "safety set (against length)",
                           "mean distance to nearest human (goal >= +30 %)", "ticks within MinDist (goal <= 0.50x)",
                           "throughput (goal >= -10 %)", "goals met"], safety_goals, "---|---|---|--:|--:|--:|--:")
    energy_table = _table(["layout", "planner", "length+energy vs length: turns per delivery (goal <= -25 %)",
                           "path length (goal <= +5 %)"], energy_goals, "---|---|--:|--:")
    return table + "\n\n" + safety_table + "\n\n" + energy_table + "\n\n" + "\n\n".join(lines) + "\n"


DETOUR_TUNING = "docs/results/priority_tradeoff_tuning/detour"
"""The choice of `human_detour`'s budget and price: one folder per price (``price_P``), ``price_2`` with the
``length`` rows."""
DETOUR_COLUMNS = ("layout", "set", "detour", "detour_price", "seed", "deliveries_per_100", "human_distance_mean",
                  "ticks_near_humans")


def priority_detour_tuning(root: Path) -> str:
    """Per budget and price tried: the mean over the tuning layouts of each figure's ratio to ``length`` (seed
    means per layout)."""
    base = root / DETOUR_TUNING
    folders = sorted((p for p in base.glob("price_*") if (p / "manifest.json").is_file()),
                     key=lambda p: float(p.name.split("_", 1)[1]))
    if not folders:
        raise ReportError(f"{base}: no price_* folder with a manifest")
    groups: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    lines = []
    for folder in folders:
        src = source(root, folder.relative_to(root).as_posix())
        for r in read_csv(src.folder / "priority_tradeoff.csv", DETOUR_COLUMNS):
            groups.setdefault((r["detour"], r["detour_price"], r["layout"]), []).append(r)
        lines.append(src.line())
    layouts = sorted({k[2] for k in groups if k[0] == ""})
    figures = ("deliveries_per_100", "human_distance_mean", "ticks_near_humans")

    def mean(rows: list[dict[str, str]], name: str) -> float:
        return statistics.fmean(_float(r, name, base) for r in rows)

    body = []
    for detour, price in sorted({k[:2] for k in groups if k[0] != ""}, key=lambda k: (float(k[0]), float(k[1]))):
        if any((detour, price, layout) not in groups or ("", "", layout) not in groups for layout in layouts):
            raise ReportError(f"{base}: budget {detour} at price {price} lacks a layout of {', '.join(layouts)}")
        ratios = [statistics.fmean(mean(groups[(detour, price, layout)], f) / mean(groups[("", "", layout)], f)
                                   for layout in layouts) for f in figures]
        seeds = len(groups[(detour, price, layouts[0])])
        body.append([detour, price, str(seeds), f"{ratios[0]:.3f}", f"{ratios[1]:.3f}", f"{ratios[2]:.2f}"])
    header = ("budget (`human_detour`)", "price per tick (× the floor's mean distance to people)", "seeds",
              "throughput ÷ `length`", "mean distance to the nearest human ÷ `length`", "ticks within MinDist ÷ `length`")
    return (f"Layouts: {', '.join(layouts)}.\n\n" + _table(header, body, "--:|--:|--:|--:|--:|--:") + "\n\n"
            + "\n\n".join(lines) + "\n")


def _relative(new: float, old: float) -> float:
    """``(new - old) / old`` (nan when either is not finite or `old` is 0)."""
    return (new - old) / old if math.isfinite(new) and math.isfinite(old) and old != 0 else math.nan


# ------------------------------------------------------------------------------------------------ POGEMA

POGEMA = "docs/results/pogema"
POGEMA_COLUMNS = ("suite", "num_agents", "instances", "name", "kind", "avg_throughput", "planner_ms_median")
POGEMA_SUITES = (("warehouse", "`wfi_warehouse`, seeds 0–9"), ("random", "random maps 000–009, seed 0"))
POGEMA_NAMES = {"baseline": "space-time A* (`baseline`)", "pibt-fleet": "PIBT as the fleet runs it", "pibt": "plain `pibt`",
                "gpibt": "guided PIBT (`gpibt`)",
                "gpibt:budget_ms=None:swap=True": "guided PIBT + swap rule (`gpibt:budget_ms=None:swap=True`)",
                "wppl:budget_ms=None:iters=300": "windowed PIBT + LNS (`wppl:budget_ms=None:iters=300`)",
                "wppl:budget_ms=None:iters=300:sparse=0.1":
                    "+ fading traffic costs (`wppl:budget_ms=None:iters=300:sparse=0.1`)",
                "ceiling": "no-interaction ceiling"}
POGEMA_RUNS = ("pibt", "baseline", "gpibt/warehouse", "gpibt/random", "gpibt-swap/warehouse", "gpibt-swap/random",
               "wppl/warehouse", "wppl/random", "wppl/warehouse-sparse", "wppl/warehouse-sparse-128-192",
               "wppl/random-sparse")
"""The folders of per-instance rows the summaries merge."""
POGEMA_ABLATION = {
    "gpibt:contra=0:wait=0:occupied_last=False:long_stall=None:refresh=0": "PIBT on shortest distances (all off)",
    "gpibt:contra=0:wait=0:long_stall=None:refresh=0": "+ occupied cells 0.5 dearer",
    "gpibt:contra=0:wait=0:refresh=0": "+ long-stall rule (18 ticks)",
    "gpibt:wait=0:refresh=0": "+ head-on traffic costs (maps made at each new goal)",
    "gpibt:wait=0": "+ maps refreshed within the budget",
    "gpibt": "+ queue costs: `gpibt` as shipped",
}
"""The ablation's planner specs, one ingredient added per row, and what each row adds."""


def _pogema_table(path: Path, shown_extra: Sequence[str]) -> str:
    rows = read_csv(path, POGEMA_COLUMNS)
    ours = [n for n in dict.fromkeys(r["name"] for r in rows if r["kind"] == "ours")]
    shown = [*ours, *shown_extra]
    by = {(r["num_agents"], r["name"]): r for r in rows}
    agents = sorted({r["num_agents"] for r in rows}, key=int)
    body = []
    for a in agents:
        cells = [a]
        for n in shown:
            r = by.get((a, n))
            cells.append(f"{_float(r, 'avg_throughput', path):.3f}" if r and r["avg_throughput"] != "" else "–")
        cells.append(", ".join(f"{by[(a, n)]['name']} {_float(by[(a, n)], 'planner_ms_median', path):.1f}"
                               for n in ours if (a, n) in by))
        body.append(cells)
    header = ("agents", *[POGEMA_NAMES.get(n, n) for n in shown], "ours: planner ms per step (median)")
    return _table(header, body, "|".join(["--:"] * (len(header) - 1) + ["---"]))


def pogema(root: Path) -> str:
    """Ours beside the published algorithms on POGEMA's lifelong warehouse suite (seeds 0-9) and random maps (000-009)."""
    src = source(root, POGEMA)
    parts = []
    for suite, what in POGEMA_SUITES:
        table = _pogema_table(src.folder / f"summary_{suite}.csv", ("RHCR", "Follower", "MATS-LP", "QPLEX", "ceiling"))
        parts.append(f"**{suite.capitalize()}** ({what}):\n\n{table}")
    runs = ", ".join(f"[`{r}/`]({POGEMA}/{r}/)" for r in POGEMA_RUNS)
    return "\n\n".join(parts) + "\n\n" + src.line() + f" Per-instance rows: {runs}.\n"


def pogema_ablation(root: Path) -> str:
    """`gpibt` with its ingredients added one at a time, on the instances that chose its parameters."""
    parts, lines = [], []
    for suite, what in (("warehouse", "`wfi_warehouse`, seeds 10–12"), ("random", "random maps 010–012")):
        src = source(root, f"{POGEMA}/ablation/{suite}")
        path = src.folder / f"summary_{suite}.csv"
        rows = read_csv(path, POGEMA_COLUMNS)
        agents = sorted({r["num_agents"] for r in rows}, key=int)
        by = {(r["num_agents"], r["name"]): r for r in rows}
        names = [*dict.fromkeys(r["name"] for r in rows if r["kind"] == "ours"), "RHCR", "Follower"]
        body = []
        for n in names:
            cells = [POGEMA_ABLATION.get(n, n), f"`{n}`" if n in POGEMA_ABLATION else "published"]
            for a in agents:
                r = by.get((a, n))
                cells.append(f"{_float(r, 'avg_throughput', path):.3f}" if r else "–")
            ms = [_float(by[(a, n)], "planner_ms_median", path) for a in agents
                  if (a, n) in by and by[(a, n)]["planner_ms_median"]]
            cells.append(f"{max(ms):.1f}" if ms else "")
            body.append(cells)
        header = ("configuration", "planner", *[f"{a} agents" for a in agents], "planner ms per step (median, worst count)")
        parts.append(f"**{suite.capitalize()}** ({what}):\n\n"
                     + _table(header, body, "---|---|" + "|".join(["--:"] * (len(header) - 2))))
        lines.append(src.line())
    return "\n\n".join(parts) + "\n\n" + "\n".join(lines) + "\n"


POGEMA_SWAP = f"{POGEMA}/gpibt-swap"
POGEMA_SWAP_TUNING = {
    "warehouse": (("`wfi_warehouse`, seeds 10–12"), ("tuning/warehouse", "tuning/warehouse-sparse")),
    "random": (("random maps 010–017"), ("tuning/random", "tuning/random-sparse")),
}
"""Per suite, the tuning runs of the new options (folders under `POGEMA_SWAP`), merged into one table."""
POGEMA_SWAP_ROWS = {
    "gpibt:budget_ms=None": "`gpibt` (64 maps refreshed per tick, no clock)",
    "gpibt:budget_ms=None:swap=True": "+ LaCAM3's swap rule",
    "gpibt:budget_ms=None:swap=True:sparse=0.1": "+ traffic costs fading below 0.1 robots per free cell",
}
"""The tuning runs' planner specs and what each adds."""


def _tuning_table(suite: str, what: str, by: dict[tuple[str, str], dict[str, str]], names: list[str],
                  row_name: Callable[[str], str]) -> str:
    """A tuning table: a row per configuration of ours (`names`, described by `row_name`), then RHCR and Follower,
    a column per agent count; `by` maps (agents, name) to its summary row."""
    agents = sorted({a for a, _ in by}, key=int)
    body = []
    for n in [*names, "RHCR", "Follower"]:
        cells = [row_name(n) if n in names else n, f"`{n}`" if n in names else "published"]
        for a in agents:
            got = by.get((a, n))
            cells.append(f"{float(got['avg_throughput']):.3f}" if got and got["avg_throughput"] else "–")
        body.append(cells)
    header = ("configuration", "planner", *[f"{a} agents" for a in agents])
    return (f"**{suite.capitalize()}** ({what}):\n\n"
            + _table(header, body, "---|---|" + "|".join(["--:"] * (len(header) - 2))))


def pogema_swap(root: Path) -> str:
    """The swap rule and the density rule on the tuning instances: each one's part, beside RHCR and Follower."""
    parts, lines = [], []
    for suite, (what, folders) in POGEMA_SWAP_TUNING.items():
        by: dict[tuple[str, str], dict[str, str]] = {}
        names: list[str] = []
        for rel in folders:
            src = source(root, f"{POGEMA_SWAP}/{rel}")
            path = src.folder / f"summary_{suite}.csv"
            for r in read_csv(path, POGEMA_COLUMNS):
                by.setdefault((r["num_agents"], r["name"]), r)
                if r["kind"] == "ours" and r["name"] not in names:
                    names.append(r["name"])
            lines.append(src.line())
        parts.append(_tuning_table(suite, what, by, names, lambda n: POGEMA_SWAP_ROWS.get(n, n)))
    return "\n\n".join(parts) + "\n\n" + "\n".join(lines) + "\n"


POGEMA_ALL = (f"{POGEMA_SWAP}/all", f"{POGEMA}/wppl/all")
"""The merged runs over every instance finished: guided PIBT with the swap rule, then windowed PIBT with LNS."""
POGEMA_ALL_TUNING = {"warehouse": "seeds 10–12", "random": "maps 010–017"}
"""Per suite, the instances among those below that chose the configurations' parameters."""


def _instances(path: Path, rows: list[dict[str, str]]) -> str:
    """The one instance count of ours at every agent count (a table over other instances per count would not compare)."""
    counts = {r["num_agents"]: r["instances"] for r in rows if r["kind"] == "ours"}
    if len(set(counts.values())) != 1:
        raise ReportError(f"{path}: the agent counts cover different instances ({counts}); "
                          "the table needs the same instances at every count")
    return next(iter(counts.values()))


def pogema_all(root: Path) -> str:
    """Both configurations on every instance of both suites they finished, beside the published means."""
    parts, lines = [], []
    for rel in POGEMA_ALL:
        src = source(root, rel)
        for suite in ("warehouse", "random"):
            path = src.folder / f"summary_{suite}.csv"
            rows = read_csv(path, POGEMA_COLUMNS)
            ours = next(r["name"] for r in rows if r["kind"] == "ours")
            n = _instances(path, rows)
            table = _pogema_table(path, ("RHCR", "Follower", "MATS-LP", "QPLEX", "ceiling"))
            parts.append(f"**{suite.capitalize()}, `{ours}`** ({n} instances at every agent count, among them the "
                         f"tuning instances, {POGEMA_ALL_TUNING[suite]}):\n\n{table}")
        lines.append(src.line())
    return "\n\n".join(parts) + "\n\n" + "\n".join(lines) + "\n"


POGEMA_TIMING_COLUMNS = ("suite", "map_name", "seed", "num_agents", "planner", "planner_ms_median", "planner_ms_p95")


def _pogema_timing(root: Path, rel: str) -> str:
    """Per planner of the timing run in `rel`: agents, seeds, median ms per step per seed, worst p95."""
    src = source(root, rel)
    path = src.folder / "pogema_warehouse.csv"
    rows = read_csv(path, POGEMA_TIMING_COLUMNS)
    body = []
    for name in dict.fromkeys(r["planner"] for r in rows):
        mine = [r for r in rows if r["planner"] == name]
        mine.sort(key=lambda r: int(r["seed"]))
        body.append([f"`{name}`", ", ".join(sorted({r["num_agents"] for r in mine}, key=int)),
                     ", ".join(r["seed"] for r in mine),
                     " / ".join(f"{_float(r, 'planner_ms_median', path):.1f}" for r in mine),
                     f"{max(_float(r, 'planner_ms_p95', path) for r in mine):.1f}"])
    header = ("planner", "agents", "seeds", "median ms per step, per seed", "p95 ms per step (worst seed)")
    return _table(header, body, "---|--:|---|--:|--:") + "\n\n" + src.line() + "\n"


def pogema_swap_timing(root: Path) -> str:
    """Planner time per step of the configurations behind the tables, measured alone under the shared lock."""
    return _pogema_timing(root, f"{POGEMA_SWAP}/timing")


POGEMA_WPPL = f"{POGEMA}/wppl"
POGEMA_WPPL_BASE = "gpibt:budget_ms=None:swap=True"
"""The configuration `wppl` is measured against on the tuning instances (its rows from `POGEMA_SWAP`'s tuning runs)."""
POGEMA_WPPL_TUNING = {
    "warehouse": ("`wfi_warehouse`, seeds 10–12", ("tuning/warehouse", "tuning/warehouse-sparse")),
    "random": ("random maps 010–017", ("tuning/random", "tuning/random-sparse")),
}
"""Per suite, the tuning runs of `wppl` (folders under `POGEMA_WPPL`), merged into one table."""


def _wppl_row_name(spec: str) -> str:
    """What a tuning run's configuration is, in words (its options beyond ``budget_ms=None``)."""
    if spec == POGEMA_WPPL_BASE:
        return "`gpibt` + swap rule: PIBT's step alone (= `wppl` with a 1-tick window, no LNS, no reuse)"
    opts = dict(o.split("=", 1) for o in spec.split(":")[1:] if "=" in o)
    iters = opts.get("iters", "300")
    parts = [f"window {opts.get('window', '8')}"]
    parts.append("no LNS" if iters == "0" else f"LNS {iters} iterations of {opts.get('neighbourhood', '8')} robots")
    parts.append("no plan reuse" if opts.get("reuse") == "False" else "plan reuse")
    if "sparse" in opts:
        parts.append(f"traffic costs fading below {opts['sparse']} robots per free cell")
    return ", ".join(parts)


def pogema_wppl(root: Path) -> str:
    """`wppl` (windowed PIBT + LNS) on the tuning instances, each ingredient's part, beside gpibt with the swap rule."""
    parts, lines = [], []
    for suite, (what, folders) in POGEMA_WPPL_TUNING.items():
        runs: list[tuple[Source, str | None]] = [(source(root, f"{POGEMA_SWAP}/tuning/{suite}"), POGEMA_WPPL_BASE)]
        runs += [(source(root, f"{POGEMA_WPPL}/{rel}"), None) for rel in folders]
        by: dict[tuple[str, str], dict[str, str]] = {}
        names = [POGEMA_WPPL_BASE]
        for src, keep in runs:
            path = src.folder / f"summary_{suite}.csv"
            for r in read_csv(path, POGEMA_COLUMNS):
                if keep is not None and r["name"] not in (keep, "RHCR", "Follower"):
                    continue
                by.setdefault((r["num_agents"], r["name"]), r)
                if keep is None and r["kind"] == "ours" and r["name"] not in names:
                    names.append(r["name"])
            lines.append(src.line())
        parts.append(_tuning_table(suite, what, by, names, _wppl_row_name))
    return "\n\n".join(parts) + "\n\n" + "\n".join(lines) + "\n"


def pogema_wppl_timing(root: Path) -> str:
    """Planner time per step of `wppl`'s reported configuration at 192 agents, measured alone under the shared lock."""
    return _pogema_timing(root, f"{POGEMA_WPPL}/timing")


POGEMA_LEARNED = f"{POGEMA}/learned"
POGEMA_LEARNED_RANDOM = f"{POGEMA}/learned-random"
POGEMA_UNLEARNED = "gpibt:budget_ms=None"
POGEMA_LEARNED_SPEC = "qtable-gpibt:budget_ms=None"


def _pogema_ratio_rows(path: Path, specs: Sequence[str], unlearned: str = POGEMA_UNLEARNED) -> list[list[str]]:
    """Per agent count: instances, the `unlearned` planner's throughput, then each spec's and its ratio to it."""
    rows = read_csv(path, POGEMA_COLUMNS)
    by = {(r["num_agents"], r["name"]): r for r in rows}
    out = []
    for a in sorted({r["num_agents"] for r in rows}, key=int):
        base = by.get((a, unlearned))
        if base is None:
            raise ReportError(f"{path}: no {unlearned} row for {a} agents")
        ref = _float(base, "avg_throughput", path)
        cells = [a, base["instances"], f"{ref:.3f}"]
        for spec in specs:
            r = by.get((a, spec))
            if r is None:
                raise ReportError(f"{path}: no {spec} row for {a} agents")
            v = _float(r, "avg_throughput", path)
            cells += [f"{v:.3f}", f"{v / ref:.3f}×"]
        out.append(cells)
    return out


def _q_weight_table(tune: Source, learned: str, unlearned: str, label: str) -> str:
    """The `q_weight` choice of a learned planner: every spec of the tuning run starting with `learned` (its options
    beyond that prefix as the column name) beside `unlearned`, per agent count."""
    path = tune.folder / "summary_warehouse.csv"
    specs = [n for n in dict.fromkeys(r["name"] for r in read_csv(path, POGEMA_COLUMNS)) if n.startswith(learned)]
    body = _pogema_ratio_rows(path, specs, unlearned)
    header: list[str] = ["agents", "instances", f"`{label}`"]
    for spec in specs:
        header += [f"`{spec.removeprefix(learned).lstrip(':') or 'q_weight=1'}`", "÷"]
    return ("Choosing `q_weight` (warehouse seeds 10–12, none of them reported above):\n\n"
            + _table(header, body, "|".join(["--:"] * len(header))))


def pogema_learned(root: Path) -> str:
    """The learned fleet (``qtable-gpibt``, a Q-table per map) beside the same planner without learning (``gpibt``)."""
    src = source(root, POGEMA_LEARNED)
    body = _pogema_ratio_rows(src.folder / "summary_warehouse.csv", [POGEMA_LEARNED_SPEC])
    header = ("agents", "instances", "without learning (`gpibt`)", "learned (`qtable-gpibt`)", "learned ÷ without")
    parts = ["**Warehouse** (`wfi_warehouse`, seeds 0–9, one table):\n\n" + _table(header, body, "--:|--:|--:|--:|--:")]
    rnd = source(root, POGEMA_LEARNED_RANDOM)
    rbody = _pogema_ratio_rows(rnd.folder / "summary_random.csv", [POGEMA_LEARNED_SPEC])
    parts.append("**Random** (maps 000–009, seed 0, a table per map, trained with the same options):\n\n"
                 + _table(header, rbody, "--:|--:|--:|--:|--:"))
    tune = source(root, f"{POGEMA_LEARNED}/tune")
    parts.append(_q_weight_table(tune, POGEMA_LEARNED_SPEC, POGEMA_UNLEARNED, "gpibt"))
    trained = src.manifest.get("training_seconds")
    note = f" Training the map's table took {trained} s (once; cached in `--policy-dir`)." if trained else ""
    runs = ", ".join(f"[`{d.name}/`]({POGEMA_LEARNED}/{d.name}/)" for d in sorted(src.folder.iterdir())
                     if d.is_dir() and d.name != "tune")
    rruns = ", ".join(f"[`{d.name}/`]({POGEMA_LEARNED_RANDOM}/{d.name}/)" for d in sorted(rnd.folder.iterdir())
                      if d.is_dir())
    rtrained = rnd.manifest.get("training_seconds")
    rnote = f" Training the ten maps' tables took {rtrained} s in all." if rtrained else ""
    return ("\n\n".join(parts) + "\n\n" + src.line() + note + f" Per-instance rows: {runs}.\n\n" + rnd.line()
            + rnote + f" Per-instance rows: {rruns}.\n\n" + tune.line() + "\n")


POGEMA_LEARNED_WPPL = f"{POGEMA}/learned-wppl"
POGEMA_WPPL_SPEC = "wppl:budget_ms=None:iters=300:sparse=0.1"
POGEMA_QWPPL_SPEC = "qtable-wppl:budget_ms=None:iters=300:sparse=0.1"
POGEMA_QWPPL_REPORTED = f"{POGEMA_QWPPL_SPEC}:q_weight=0.5"
"""The reported learned configuration: `q_weight` chosen on warehouse seeds 10-12 (the block's tuning table)."""


def pogema_learned_wppl(root: Path) -> str:
    """The learned fleet inside the new planner (``qtable-wppl``) beside ``wppl`` with the same options."""
    header = ("agents", "instances", "without learning (`wppl`)", "learned (`qtable-wppl`)", "learned ÷ without")
    parts, lines = [], []
    for suite, title in (("warehouse", "**Warehouse** (`wfi_warehouse`, seeds 0–9, one table):"),
                         ("random", "**Random** (maps 000–009, seed 0, a table per map):")):
        src = source(root, f"{POGEMA_LEARNED_WPPL}/{suite}")
        body = _pogema_ratio_rows(src.folder / f"summary_{suite}.csv", [POGEMA_QWPPL_REPORTED], POGEMA_WPPL_SPEC)
        parts.append(title + "\n\n" + _table(header, body, "--:|--:|--:|--:|--:"))
        lines.append(src.line())
    tune = source(root, f"{POGEMA_LEARNED_WPPL}/tune")
    parts.append(_q_weight_table(tune, POGEMA_QWPPL_SPEC, POGEMA_WPPL_SPEC, "wppl"))
    runs = root / POGEMA_LEARNED_WPPL / "runs"
    rows = ", ".join(f"[`runs/{d.name}/`]({POGEMA_LEARNED_WPPL}/runs/{d.name}/)" for d in sorted(runs.iterdir())
                     if d.is_dir()) if runs.is_dir() else ""
    rows = f" The learned runs' per-instance rows: {rows}." if rows else ""
    return "\n\n".join(parts) + "\n\n" + "\n\n".join([*lines, tune.line()]) + rows + "\n"


# ------------------------------------------------------------------------------------------ fault suite

FAULTS = "docs/results/faults"
FAULT_COLUMNS = ("scenario", "database", "acknowledged", "completed", "lost", "duplicated", "server_errors",
                 "statuses", "recovery_seconds")


def faults(root: Path) -> str:
    """The service's fault suite: per scenario, tasks acknowledged, completed, lost, duplicated, what clients saw."""
    src = source(root, FAULTS)
    rows = [[r["scenario"], r["database"], r["acknowledged"], r["completed"], r["lost"], r["duplicated"],
             r["server_errors"], r["statuses"], r["recovery_seconds"], r.get("takeover_seconds") or "", r.get("note") or ""]
            for r in read_csv(src.folder / "faults.csv", FAULT_COLUMNS)]
    header = ("scenario", "database", "acknowledged", "completed", "lost", "duplicated", "5xx other than 503",
              "statuses clients saw", "recovery s", "takeover s", "note")
    return _table(header, rows, "---|---|--:|--:|--:|--:|--:|---|--:|--:|---") + "\n\n" + src.line() + "\n"


# ------------------------------------------------------------------------------------ the service at scale

BATCH_INTAKE = "docs/results/batch_intake"
BATCH_COLUMNS = ("database", "mode", "clients", "tasks", "tasks_per_s", "request_p50_ms", "request_p99_ms", "server_cpu_us_per_task",
                 "errors")


def batch_intake(root: Path) -> str:
    """Tasks accepted per second through POST /tasks/batch beside single POST /tasks, and what a task costs the server."""
    src = source(root, BATCH_INTAKE)
    path = src.folder / "batch_intake.csv"
    rows = []
    for r in read_csv(path, BATCH_COLUMNS):
        cpu = _float(r, "server_cpu_us_per_task", path)
        rows.append([r["database"], r["mode"], r["clients"], r["tasks"], f"{_float(r, 'tasks_per_s', path):,.0f}",
                     r["request_p50_ms"], r["request_p99_ms"], f"{cpu:,.1f}", f"{1e6 / cpu:,.0f}" if cpu > 0 else "–", r["errors"]])
    header = ("database", "mode", "connections", "tasks", "tasks/s", "request p50 ms", "request p99 ms", "server CPU µs/task",
              "tasks/s on one free core", "errors")
    return _table(header, rows, "---|---|--:|--:|--:|--:|--:|--:|--:|--:") + "\n\n" + src.line() + "\n"


SERVED_SCALE = "docs/results/served_scale"
SERVED_COLUMNS = ("database", "robots", "planner", "target_hz", "minutes", "tick_hz", "healthz_p50_ms", "healthz_p95_ms",
                  "server_cpu_percent", "rss_mib_max", "delta_bytes_per_tick", "full_bytes_per_tick", "slow_client_resyncs",
                  "tasks_acknowledged", "tasks_completed", "tasks_lost")


def served_scale(root: Path) -> str:
    """A served fleet of 1,000 robots: tick rate, /healthz, server CPU and memory, stream bytes per tick, tasks."""
    src = source(root, SERVED_SCALE)
    rows = [[r["database"], r["robots"], r["planner"], r["target_hz"], r["minutes"], r["tick_hz"], r["healthz_p50_ms"], r["healthz_p95_ms"],
             r["server_cpu_percent"], _cpu_ms_per_tick(r), r["rss_mib_max"], r["delta_bytes_per_tick"], r["full_bytes_per_tick"],
             r["slow_client_resyncs"], r["tasks_acknowledged"], r["tasks_completed"], r["tasks_lost"]]
            for r in read_csv(src.folder / "served_scale.csv", SERVED_COLUMNS)]
    header = ("database", "robots", "planner", "target Hz", "minutes", "ticks/s", "/healthz p50 ms", "p95 ms", "server CPU %",
              "server CPU ms/tick", "RSS MiB (max)", "delta bytes/tick", "full bytes/tick", "slow client resyncs", "tasks acknowledged",
              "completed", "lost")
    return _table(header, rows, "---|--:|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:") + "\n\n" + src.line() + "\n"


def _cpu_ms_per_tick(row: dict[str, str]) -> str:
    """The server's CPU time per tick (its CPU share over its tick rate): what a tick costs, whatever the machine's load."""
    hz = float(row["tick_hz"])
    return f"{10 * float(row['server_cpu_percent']) / hz:.1f}" if hz > 0 else ""


# ---------------------------------------------------------------------------------------------- pages

# ------------------------------------------------------------------------------------------- scaling

SCALING = "docs/results/scaling"
SCALING_COLUMNS = ("map", "planner", "robots", "ticks", "first_tick_ms", "tick_ms_median", "tick_ms_p95",
                   "plan_ms_median", "plan_cpu_ms_median", "world_ms_median", "cpu_ms_median", "deliveries_per_tick",
                   "peak_rss_mib",
                   "cache_hit_rate", "bfs_ms_per_goal", "cache_mib")
SCALING_MAPS = {"movingai": "MovingAI warehouse-10-20-10-2-1", "lorr": "LoRR warehouse (500 × 140)"}


def scaling(root: Path) -> str:
    """`python -m benchmarks.scale`: per planner and fleet size, planning time (whole tick, the planner's
    part, CPU), the first tick, throughput, peak memory and the distance cache's figures."""
    src = source(root, SCALING)
    path = src.folder / "scale.csv"
    rows = read_csv(path, SCALING_COLUMNS)
    out = []
    for r in rows:
        out.append([SCALING_MAPS.get(r["map"], r["map"]), PLANNER_NAMES.get(r["planner"], f"`{r['planner']}`"),
                    f"{_float(r, 'robots', path):,.0f}", f"{_float(r, 'ticks', path):.0f}",
                    f"{_float(r, 'tick_ms_median', path):,.1f}", f"{_float(r, 'tick_ms_p95', path):,.1f}",
                    f"{_float(r, 'plan_ms_median', path):,.1f}", f"{_float(r, 'plan_cpu_ms_median', path):,.1f}",
                    f"{_float(r, 'world_ms_median', path):,.1f}",
                    f"{_float(r, 'cpu_ms_median', path):,.1f}", f"{_float(r, 'first_tick_ms', path) / 1000:,.2f}",
                    f"{_float(r, 'deliveries_per_tick', path):.3f}", f"{_float(r, 'peak_rss_mib', path):,.0f}",
                    f"{100 * _float(r, 'cache_hit_rate', path):.1f}%", f"{_float(r, 'bfs_ms_per_goal', path):.2f}",
                    f"{_float(r, 'cache_mib', path):,.0f}"])
    header = ["map", "planner", "robots", "ticks", "ms/tick median", "p95", "planner ms", "planner CPU ms", "world ms",
              "CPU ms",
              "first tick s", "deliveries/tick", "peak MiB", "cache hits", "BFS ms/goal", "cache MiB"]
    return _table(header, out, "|".join(["---"] * 2 + ["--:"] * 14)) + "\n\n" + src.line()


# -------------------------------------------------------------------------------------- training at scale

TRAIN_SCALE = "docs/results/train_scale"
TRAIN_RUN_COLUMNS = ("case", "robots", "train_s", "agent_steps", "agent_steps_per_s", "schedule", "lifelong_episodes",
                     "max_steps", "eval_episodes", "success_rate", "episode_success_rate", "collision_rate")
TRAIN_STAGE_COLUMNS = ("case", "stage", "env_stage", "lifelong", "episodes", "robots", "ticks", "agent_steps",
                       "seconds", "share", "final_success", "final_throughput")
TRAIN_CASES = {"big_64": "big_64 (64 × 64)", "movingai_1000": "MovingAI warehouse-10-20-10-2-1"}


def train_scale(root: Path) -> str:
    """`python -m benchmarks.train_scale`: `warehouse train`'s defaults on big fleets: training time, greedy
    success, and per stage its episodes, ticks, agent-steps and seconds."""
    src = source(root, TRAIN_SCALE)
    runs_path, stages_path = src.folder / "runs.csv", src.folder / "stages.csv"
    runs = read_csv(runs_path, TRAIN_RUN_COLUMNS)
    top = [[TRAIN_CASES.get(r["case"], r["case"]), f"{_float(r, 'robots', runs_path):,.0f}",
            r["schedule"].replace(" ", ", "), r["lifelong_episodes"], r["max_steps"],
            f"{_float(r, 'train_s', runs_path):.1f}", f"{_float(r, 'agent_steps', runs_path) / 1e6:,.1f} M",
            f"{_float(r, 'agent_steps_per_s', runs_path) / 1e6:.2f} M",
            f"{_float(r, 'success_rate', runs_path):.3f} ({_float(r, 'episode_success_rate', runs_path):.3f})",
            r["eval_episodes"]] for r in runs]
    header = ["layout", "robots", "schedule (stages 1-4)", "lifelong episodes", "step limit", "training s",
              "agent-steps", "agent-steps/s", "greedy success (whole episodes)", "eval episodes"]
    stage_rows = []
    for r in read_csv(stages_path, TRAIN_STAGE_COLUMNS):
        lifelong = r["lifelong"] == "True"
        measure = (f"{_float(r, 'final_throughput', stages_path):.2f} per 100 ticks" if lifelong
                   else f"{_float(r, 'final_success', stages_path):.2f}")
        stage_rows.append([TRAIN_CASES.get(r["case"], r["case"]), r["stage"],
                           r["env_stage"] + (" lifelong" if lifelong else ""),
                           f"{_float(r, 'episodes', stages_path):,.0f}", f"{_float(r, 'robots', stages_path):,.0f}",
                           f"{_float(r, 'ticks', stages_path):,.0f}",
                           f"{_float(r, 'agent_steps', stages_path):,.0f}", f"{_float(r, 'seconds', stages_path):.1f}",
                           f"{100 * _float(r, 'share', stages_path):.0f}%", measure])
    stage_header = ["layout", "stage", "env stage", "episodes", "robots", "ticks", "agent-steps", "seconds",
                    "share of the time", "final moving success / throughput"]
    return (_table(header, top, "---|--:|---|--:|--:|--:|--:|--:|--:|--:") + "\n\n"
            + _table(stage_header, stage_rows, "---|--:|---|--:|--:|--:|--:|--:|--:|--:") + "\n\n" + src.line())


FLEET_CHOICE = "docs/results/train_scale/choice"
FLEET_CHOICE_COLUMNS = ("layout", "robots", "variant", "schedule", "lifelong_episodes", "agent_steps", "starts",
                        "success_rate", "episode_success_rate")
FLEET_VARIANTS = {"map": "the map's schedule, 300 lifelong", "fleet": "stage 4 × 8 / n, lifelong × 16 / n (default)",
                  "fleet8": "both × 8 / n", "stage4": "stage 4 × 8 / n, 300 lifelong",
                  "lifelong8": "the map's stage 4, lifelong × 8 / n"}


def fleet_choice(root: Path) -> str:
    """`python -m experiments.fleet_schedule`: greedy success of a shared table trained with the map's
    schedule and with shortened stage 4 / lifelong stages, on the layouts that chose the fleet rule."""
    src = source(root, FLEET_CHOICE)
    path = src.folder / "choice.csv"
    cells: dict[tuple[str, str], dict[str, dict[str, str]]] = {}
    for r in read_csv(path, FLEET_CHOICE_COLUMNS):
        cells.setdefault((r["layout"], r["variant"]), {})[r["starts"]] = r
    rows = []
    for (layout, variant), by in cells.items():
        first = next(iter(by.values()))
        rows.append([f"`{layout}`", first["robots"], FLEET_VARIANTS.get(variant, variant),
                     first["schedule"].split()[-1], first["lifelong_episodes"],
                     f"{_float(first, 'agent_steps', path) / 1e6:.1f} M",
                     *(f"{_float(by[s], 'success_rate', path):.3f} ({_float(by[s], 'episode_success_rate', path):.3f})"
                       if s in by else "" for s in ("fixed", "random"))])
    header = ["layout", "robots", "variant", "stage-4 episodes", "lifelong episodes", "agent-steps",
              "success, fixed starts (whole episodes)", "random starts"]
    return _table(header, rows, "---|--:|---|--:|--:|--:|--:|--:") + "\n\n" + src.line()


BLOCKS: dict[str, Callable[[Path], str]] = {
    "table12": table12_headline,
    "table12-full": table12_full,
    "ablation": ablation,
    "scalability": scalability_headline,
    "scalability-full": scalability_full,
    "layouts": layouts,
    "builtin-layouts": builtin_layouts_table,
    "lifelong": lifelong,
    "peers": peers,
    "timings": timings,
    "route": route_priorities,
    "priority-tradeoff": priority_tradeoff,
    "priority-reference": priority_reference,
    "priority-detour-tuning": priority_detour_tuning,
    "priority-bound": priority_bound,
    "faults": faults,
    "batch-intake": batch_intake,
    "served-scale": served_scale,
    "train-scale": train_scale,
    "fleet-choice": fleet_choice,
    "pogema": pogema,
    "scaling": scaling,
    "pogema-ablation": pogema_ablation,
    "pogema-swap": pogema_swap,
    "pogema-swap-timing": pogema_swap_timing,
    "pogema-all": pogema_all,
    "pogema-wppl": pogema_wppl,
    "pogema-wppl-timing": pogema_wppl_timing,
    "pogema-learned": pogema_learned,
    "pogema-learned-wppl": pogema_learned_wppl,
    "note-hold-back": note_hold_back,
    "note-wait-cost": note_wait_cost,
    "note-turn-back": note_turn_back,
    "note-held-out-rules": note_held_out_rules,
}

RESULTS_SECTIONS = (
    ("Table 12 (thesis section 4.6)", "table12-full",
     "tl-cl and the five other strategies of thesis Table 12 on the default 21×21 warehouse, thesis "
     "schedules; robot-level success of greedy play on 200 unseen episodes per seed."),
    ("Ablation of the tuned configuration", "ablation",
     "tl-cl with one choice of the tuned configuration undone at a time (docs/method.md)."),
    ("Scalability (thesis 4.6.4, Fig. 47)", "scalability-full",
     "2 to 7 robots deliver 10 objects queued at tick 0, until every robot is back at its desk; the same "
     "tasks and seeds for every method."),
    ("Hard and held-out layouts", "layouts",
     "tl-cl with the CLI's defaults on each layout, 5 seeds × 200 greedy episodes, fixed and random starts."),
    ("Lifelong throughput of the served planners", "lifelong",
     "The service's fleet simulation with the task queue kept full."),
    ("Speed against the peers", "peers",
     "Uniformly random actions, resets included, the median of 5 rounds of POGEMA and ours in turn."),
    ("Routes with priorities (thesis section 3.1, Figs. 27-30)", "route",
     "`warehouse route` on the thesis's Maps 1-4 (rebuilt from the figures' descriptions), start top left, goal "
     "bottom right, with the two priority sets of thesis 4.1.1, MinDist 3, N = 10."),
    ("Priorities in the served planners: the trade-off", "priority-tradeoff",
     "`python -m experiments.priority_tradeoff`: the served fleet on 1,000 lifelong ticks with each priority set, "
     "planners `pibt`, `gpibt` and `baseline` (space-time A*) with the set as their route costs (no training), and "
     "`qtable` on tl-cl (tuned) trained with the set; weights chosen on the tuning layouts tune_ring_17 and "
     "tune_comb_25. `length+clearance` is `length+safety` with a humans' reach of 4 cells for routing "
     "(`human_reach`: a person's cost falls off from MinDist to zero at 4 cells), the reach chosen among 4, 5, 6 and "
     "8 on the same tuning layouts with `pibt` (docs/results/priority_tradeoff_tuning/clearance/); the distances and "
     "MinDist measured are the same for every set. `baseline` leaves the clearance out (its windowed search would "
     "wait out its window rather than cross the field), so it has no `length+clearance` row. `length+detour` is "
     "`length` with a time budget for keeping away from people (`human_detour` 1.25: a leg may take 1.25 times its "
     "shortest route, and while it has time to spare the robot takes the route farthest from the nearest person, "
     "each tick priced at twice the floor's mean distance to people; `warehouse.planners.detour`), the budget and "
     "price chosen on tune_ring_17, tune_comb_25, rooms_33, narrow_35, ring_31 and lshape_45 with `pibt` "
     "(docs/results/priority_tradeoff_tuning/detour/); `pibt`, `gpibt` and `qtable` honour it, `wppl` and `baseline` do not."),
    ("Choosing the budget for keeping away from people", "priority-detour-tuning",
     "`python -m experiments.priority_tradeoff --planner pibt --detour-price P` with the sets `length` and "
     "`detour B` on layouts the trade-off study does not report, 10 seeds and 1,000 ticks each: every budget B and "
     "price P tried, as the mean over the layouts of its ratio to `length`. The rule: the largest mean distance "
     "to people with the mean throughput at 0.95 or more; it chose B = 1.25 at price 2 (`DETOUR` and "
     "`warehouse.planners.detour.DETOUR_PRICE`), the `length+detour` set above."),
    ("How far from people routes can go", "priority-reference",
     "`python -m experiments.human_reference`: the fleets of the trade-off study (the same layouts, sets, planners, "
     "seeds and 1,000 ticks) with, over the same ticks and the same people, the mean Euclidean distance to the "
     "nearest human from every free cell of the layout and from its desks and goals. Every delivery goes from a "
     "desk to a goal, so a fleet that keeps as far from people as those cells are can gain distance only by "
     "detours; the last column is what the safety goal (+30 % over `length`) would ask of the `length` rows. People "
     "step around robots, so their walks, and with them the floor's figures, differ a little from set to set."),
    ("The ceiling of the safety goal", "priority-bound",
     "`python -m experiments.human_distance_bound`: the `length` fleets of the trade-off study (the same layouts, "
     "planners, seeds and 1,000 ticks) cut into trips at the end of every leg (a pick-up at a desk, a delivery at a "
     "goal, the way home), and for each trip the largest sum of distances to the nearest human that any "
     "four-connected path with waits between the same two cells could collect in each length of time, from the "
     "shortest up to 4 times the trip's own, the people where they were at those ticks (space-time dynamic "
     "programming). The ceiling at a share of the throughput kept is the largest mean over the run's robot-ticks "
     "when the trips may take the run's robot-ticks divided by that share, the extra time spread over the trips "
     "however helps most (a Lagrangian bound of that allocation). The model is generous: no other robot is in the "
     "way, every person's walk is known in advance, and a trip starts when it did. Within it, a planner with at most 10 % "
     "throughput cost on every seed cannot pass the 90 % ceiling. The last column is no bound: the same trips, with "
     "the time of the 90 % ceiling spread over them in proportion to their own, by a robot without foresight that "
     "each tick takes the first move of the path keeping farthest from the people where they are now, in exactly "
     "the ticks its trip has left (no other robot in the way either); its change is against the fleet's mean. "
     "The served planners' `human_detour` (the `length+detour` rows above) is that robot inside the fleet, with a "
     "price on every tick and PIBT settling the conflicts."),
    ("POGEMA's lifelong benchmark", "pogema",
     "`warehouse benchmark pogema`: POGEMA 1.3.0's own environment and `avg_throughput` (targets reached ÷ 256 "
     "steps) on `wfi_warehouse` (seeds 0–9) and on random maps 000–009, the published algorithms' means on the "
     "same instances; every run checks itself (0 refused moves, POGEMA's metric equals a recount). `gpibt`'s "
     "and `wppl`'s parameters were chosen on other instances (warehouse seeds 10–12, random maps 010–017). Planning times "
     "were measured with other jobs running on the 2 cores (the manifests record the load); the swap rule's run "
     "ran at lowest priority beside them, so its times are no timing figure (that is in \"Planning time of those "
     "configurations\" below)."),
    ("What each ingredient of guided PIBT gives", "pogema-ablation",
     "`gpibt` with its ingredients added one at a time, on the instances its parameters were chosen on (none of "
     "them reported above)."),
    ("Guided PIBT with the swap rule", "pogema-swap",
     "Two options of `gpibt`, off by default, on the instances that chose them (none of them reported above): "
     "`swap=True`, LaCAM3's swap rule inside the PIBT search (two robots that must pass each other in a corridor "
     "rotate through the nearest junction), and `sparse=0.1`, the traffic costs scaled by min(1, robots per free "
     "cell ÷ 0.1). Every run here is by iteration count (`budget_ms=None`: 64 maps refreshed per tick, no clock), "
     "so its figures depend on nothing but the instance and the code."),
    ("Planning time of those configurations", "pogema-swap-timing",
     "The swap rule's configuration at 192 agents on warehouse seeds 0–2, beside the same with the 20 ms clock "
     "and `gpibt` as shipped, run one at a time while holding the machine's measurement lock (other jobs still "
     "running at lowest priority; the manifest records the load): POGEMA's `planner_ms` per step, the planner's "
     "wall time only. By iteration count the planner refreshes 64 maps every tick whatever the time; with the clock "
     "refreshing stops once 12 ms of the 20 are spent, so that run's throughput depends on the machine's load."),
    ("Windowed PIBT with LNS repair", "pogema-wppl",
     "`wppl` (`warehouse.planners.wppl`): each tick a conflict-free plan of `window` ticks per robot, started from "
     "a rollout of gpibt's PIBT (with the swap rule) or from last tick's plan shifted by one tick, improved by LNS "
     "(the paths of a few robots removed and replanned by space-time A* against the others', kept when the sum of "
     "costs did not rise), of which every robot takes the first step. On the instances that chose its "
     "parameters (none of them reported above), each ingredient added in turn, beside `gpibt` with the swap rule "
     "(its rows from that option's tuning run); a 1-tick window without LNS or reuse takes exactly gpibt's step "
     "(a test checks it), so the window alone adds nothing. The last rows add fading traffic costs "
     "(`sparse=0.1`, the configuration of the tables above; `wppl` as shipped leaves it off, since on the served "
     "big_64 fleet among people it jams), run after the other rows had chosen the window, neighbourhood and "
     "reuse. Every run is by iteration count (`budget_ms=None`), so its figures depend on nothing but the "
     "instance and the code."),
    ("Planning time of windowed PIBT with LNS", "pogema-wppl-timing",
     "`wppl:budget_ms=None:iters=300:sparse=0.1` (by iteration count, the configuration of the throughput "
     "tables) and `wppl` with the 20 ms clock (at 192 agents the fleet is denser than 0.1 robots per free cell, so "
     "`sparse` changes nothing: this is also `wppl` as shipped) at 192 agents on warehouse seeds 0–2, run "
     "one at a time while holding the machine's measurement lock (other jobs still "
     "running at lowest priority; the manifest records the load): POGEMA's `planner_ms` per step, the planner's "
     "wall time only."),
    ("Beyond seeds 0–9: every instance finished", "pogema-all",
     "`gpibt:budget_ms=None:swap=True` and `wppl:budget_ms=None:iters=300:sparse=0.1`, the configurations of the "
     "tables above, each on all 128 instances of both suites, the published algorithms' means on the same instances (a "
     "published file that lacks an instance shows –; MATS-LP has 50 warehouse seeds). The instances that chose "
     "the parameters are included; docs/results/pogema/README.md names the runs merged. The runs ran at lowest "
     "priority beside other jobs, so their planner times are no timing figure."),
    ("The learned fleet on POGEMA's benchmark", "pogema-learned",
     "`warehouse benchmark pogema --planner qtable-gpibt --policy-dir DIR`: guided PIBT ranking each move by its "
     "cost-to-go plus the excess steps a Q-table learned (`warehouse.planners.qgpibt`), a table trained once per map "
     "(on `wfi_warehouse` its 480 target cells are the destinations, on a random map every free cell) in a lifelong stage on POGEMA-style targets "
     "(`warehouse.pogema.learned`), beside `gpibt` with the same options (both by iteration count, "
     "`budget_ms=None`, so neither depends on the machine's load); POGEMA's `avg_throughput`, warehouse seeds "
     "0–9 and random maps 000–009. `q_weight` was chosen on warehouse seeds 10–12."),
    ("The learned fleet inside windowed PIBT with LNS", "pogema-learned-wppl",
     "`warehouse benchmark pogema --planner qtable-wppl:budget_ms=None:iters=300:sparse=0.1:q_weight=0.5 "
     "--policy-dir DIR`: `wppl` as reported above, each busy robot's cost-to-go map plus the extra steps the map's "
     "Q-table learned from each cell (`warehouse.planners.qwppl`: the state-value form of the learned excess, lowered "
     "to rise by at most half a step per cell, used by the rollout, the plan-reuse check and every LNS repair), the "
     "tables trained as in the section above "
     "(`warehouse.pogema.learned`, default options), beside `wppl` with the same options; POGEMA's "
     "`avg_throughput`, warehouse seeds 0–9 and random maps 000–009. `q_weight` was chosen on warehouse seeds "
     "10–12. The `wppl` rows are the reported runs of the section on windowed PIBT, merged by `--from` (`wppl` "
     "makes the same moves at this commit: its nine rows on seeds 10–12 in the tuning run below equal those of the "
     "earlier runs in docs/results/pogema/wppl/)."),
    ("Faults the service survives", "faults",
     "`python -m benchmarks.faults`: 4 clients post tasks with Idempotency-Keys and retries while the fault "
     "happens; every acknowledged task is then looked up and waited for (docs/service.md, operations). The owner_* "
     "scenarios run two services on one PostgreSQL, the clients posting to both; takeover s is the time from a freeze of "
     "the fleet's owner to the other process owning the fleet, one figure per freeze."),
    ("Simulation at scale", "scaling",
     "`python -m benchmarks.scale`: the served fleet's lifelong world (seed 0, no humans) on the MovingAI map "
     "(50 desks, 500 goals) and on the League of Robot Runners' map with its own E/S marks, each case in a fresh "
     "process. ms/tick is the whole tick's wall time (median and p95 over the ticks after the first): the "
     "planner's part plus the world's (arrivals, the stall rule, moves, dispatch); planner ms is the planner's part "
     "(wall), planner CPU ms and CPU ms the process's CPU time over the planner's part and over the whole tick, "
     "which move less with the machine's load than wall time. `gpibt` keeps a cost-to-go map per robot while those "
     "fit in 512 MiB and plans from the shared distance rows beyond (`maps=auto`: per-robot maps on the MovingAI "
     "map, shared on the LoRR map). Space-time A* stops at the 100 robots of `--caps` (it replans every robot every "
     "tick). `wppl` (by iteration count, as a fleet runs it) runs on the MovingAI map at 10, 100 and 1,000 robots "
     "(`--caps wppl=1000`). `qtable` runs on the MovingAI map only, every fleet size on the layout and policy of "
     "`warehouse train --robots 1000` there (`--policy`; its table of cells × destinations × occupancy is 3.3 GiB in "
     "memory, so a process peaks near 7 GiB); on the LoRR map such a table would not fit. First tick: a new process's, "
     "loading the compiled kernels from numba's disk cache. Cache: the shared distance rows "
     "(`warehouse.distances`)."),
    ("Bulk task intake", "batch-intake",
     "`python -m benchmarks.batch_intake`: tasks accepted (answered 201, so stored) per second through POST /tasks/batch "
     "(1,000 tasks a request, each with an idempotency key) beside single POST /tasks, one fleet ticking at 10 Hz meanwhile; "
     "the last column divides a second of CPU by the server's CPU per task (docs/service.md, bulk intake)."),
    ("A served fleet of 1,000 robots", "served-scale",
     "`python -m benchmarks.served_scale`: POST /fleets with 1,000 robots on the MovingAI warehouse-10-20-10-2-1 map, "
     "tasks topped up by POST /tasks/batch, a delta and a full stream client and a slow one (docs/service.md, the stream). "
     "Server CPU ms/tick divides the server's CPU share by its tick rate: what a tick costs the server (the fleet, its "
     "writes, the stream, the requests), which moves less with the machine's load than the tick rate does."),
    ("Training at scale", "train-scale",
     "`python -m benchmarks.train_scale`: `warehouse train` with only the layout and the robots given (tl-cl, "
     "tuned, seed 0, one shared table by the fleet's rule, the schedule shortened by the fleet: "
     "docs/hard_layouts.md), then `warehouse evaluate`'s greedy play (fixed starts, seed 0); the time is the "
     "training's, after the kernels are loaded."),
    ("How long things take", "timings", "Wall time of the runs above on this 2-core machine."),
)


RESULTS_PICTURES = (
    ("table12-full", "Learning curves of the tuned configuration, one panel per strategy",
     "table12/learning_curves_tuned.png"),
    ("table12-full", "Learning curves of the faithful configuration", "table12/learning_curves_faithful.png"),
    ("scalability-full", "Ticks to finish against robots: median and interquartile range per method",
     "scalability/scalability.png"),
    ("route", "Map 1: red length and energy, green all three priorities; arrows: the first set's policy",
     "route/map1.png"),
    ("route", "Map 3", "route/map3.png"),
    ("route", "Map 4", "route/map4.png"),
    ("scaling", "The planner's median ms per tick and deliveries per tick against robots (log scales; dotted: 1 s)",
     "scaling/scale.png"),
    ("priority-tradeoff", "Deliveries per 100 ticks against the mean distance to the nearest human as K_s rises",
     "priority_tradeoff/tradeoff.png"),
    ("priority-bound", "The ceiling of the mean distance to people over the fleet's, against the throughput kept",
     "priority_tradeoff/bound/bound.png"),
)
"""Pictures the studies draw beside their CSV, shown under their table on the results page."""


def block(name: str, root: Path) -> str:
    try:
        make = BLOCKS[name]
    except KeyError:
        raise ReportError(f"unknown results block {name!r} (known: {', '.join(sorted(BLOCKS))})") from None
    return make(root).rstrip("\n") + "\n"


def fill(text: str, root: Path, where: str) -> str:
    """``text`` with every generated block rewritten; unbalanced or unknown markers are errors."""
    out: list[str] = []
    pos = 0
    open_name: str | None = None
    for m in MARKER.finditer(text):
        name, kind = m.group(1), m.group(2)
        line = text.count("\n", 0, m.start()) + 1
        if kind == "begin":
            if open_name is not None:
                raise ReportError(f"{where}:{line}: block {name!r} begins inside block {open_name!r}")
            out.append(text[pos:m.end()])
            try:
                out.append("\n" + block(name, root))
            except ReportError as exc:
                raise ReportError(f"{where}:{line}: {exc}") from None
            open_name = name
        else:
            if open_name != name:
                raise ReportError(f"{where}:{line}: end of block {name!r} without its begin")
            open_name = None
            out.append(m.group(0))
        pos = m.end()
    if open_name is not None:
        raise ReportError(f"{where}: block {open_name!r} has no end marker")
    out.append(text[pos:])
    return "".join(out)


def results_page(root: Path) -> str:
    parts = ["# Results\n",
             "Generated by `make results` (`python -m warehouse.report`) from the raw files under "
             "[docs/results/](results/); do not edit by hand. Each table names the command, commit, date and "
             "machine load of the run behind it (the 1-minute load average at its start and end); the machine "
             "has 2 cores shared with other jobs, so times are upper bounds. What each study measures: [benchmarks.md](benchmarks.md).\n"]
    for title, name, intro in RESULTS_SECTIONS:
        body = block(name, root).replace("](docs/results/", "](results/")
        pictures = "".join(f"\n![{alt}](results/{rel})\n" for key, alt, rel in RESULTS_PICTURES
                           if key == name and (root / "docs" / "results" / rel).exists())
        parts.append(f"## {title}\n\n{intro}\n\n{body}{pictures}")
    return "\n".join(parts)


def render_all(root: Path) -> dict[Path, str]:
    """Every page's generated text, keyed by path; pages without markers are left out."""
    pages: dict[Path, str] = {root / RESULTS_PAGE: results_page(root)}
    for rel in PAGES:
        path = root / rel
        if not path.exists():
            continue
        text = path.read_text()
        if MARKER.search(text):
            filled = fill(text, root, rel)
            if rel.startswith("docs/"):
                filled = _relink(filled)
            pages[path] = filled
    return pages


def _relink(text: str) -> str:
    """Source links inside docs/ pages point into results/ rather than docs/results/."""
    return text.replace("](docs/results/", "](results/")


# ------------------------------------------------------------------------------------------------ CLI


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("report", help="rebuild docs/results.md and the README's results tables",
                       description=__doc__.split("\n\n")[0] if __doc__ else None)
    _options(p)
    p.set_defaults(func=run)


def _options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 when a page is out of date")
    p.add_argument("--root", type=Path, default=ROOT, help="the repository (default: this checkout)")


def run(args: argparse.Namespace) -> int:
    root: Path = args.root
    if not (root / "docs" / "results").is_dir():
        print(f"warehouse report: error: --root {root}: no docs/results/ folder there (not a checkout?)",
              file=sys.stderr)
        return 2
    try:
        pages = render_all(root)
    except ReportError as exc:
        print(f"warehouse report: error: {exc}", file=sys.stderr)
        return 2
    stale = [p for p, text in pages.items() if not p.exists() or p.read_text() != text]
    if args.check:
        for p in stale:
            print(f"{p.relative_to(root)} is out of date: run make results", file=sys.stderr)
        return 1 if stale else 0
    for p in stale:
        p.write_text(pages[p])
        print(f"wrote {p.relative_to(root)}")
    if not stale:
        print("every results table is up to date")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m warehouse.report", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    _options(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
