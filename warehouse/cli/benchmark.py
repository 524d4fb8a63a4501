"""`warehouse benchmark pogema`: the project's planners on POGEMA's lifelong benchmark, beside the published ones.

    warehouse benchmark pogema --suite {warehouse,random} [--agents 32,64,...] [--seeds 0-9 | --maps 0-9]
        [--planner NAME[,NAME...]] [--jobs N] [--backend local|ray] --out DIR

(also ``python -m warehouse.pogema benchmark pogema ...``). Every instance is
one of the published ones (`warehouse.pogema.published`), played in POGEMA
1.3.0's own environment with its own metric through the bridge
(`warehouse.pogema.bridge`, which checks itself every step). Instances run
in parallel on local processes or on Ray (`curricula.sweeps.run_sweep`, as
the other sweeps). Writes, in DIR:

* ``pogema_SUITE.csv``: one row per instance and planner (suite, map_name,
  seed, num_agents, planner, avg_throughput, planner_ms_median,
  planner_ms_p95, refused_moves, then the recount, the ceiling and times);
* ``summary_SUITE.csv``: per agent count, each of ours, each published
  algorithm (mean over the same instances) and the no-interaction ceiling;
* ``manifest.json``: the command, commit, date, machine load, versions
  (written at the start with ``"finished": false``, completed at the end).

With ``--from DIR ...`` it runs nothing: it merges finished runs, prints their
table and, with ``--out``, writes ``summary_SUITE.csv`` and a merge manifest
(`merge_manifest`: the merging command per suite, and per merged folder its
run's command, commit, date and load) unless the folder holds a run's own
manifest, which is kept.

While it runs, each finished instance is appended to ``pogema_SUITE.partial.csv``
(removed at the end), so an interrupted run keeps what it finished.

and prints the summary table, with our planners' time per step.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from warehouse.cli import add_command, add_subcommands, examples

MAP_PREFIX = "validation-random-seed-"


class UsageError(ValueError):
    """A bad option value; printed as ``warehouse benchmark pogema: error: ...`` with exit code 2."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``benchmark`` with its ``pogema`` subcommand to the `warehouse` command's subparsers."""
    bench = add_command(sub, "benchmark", "benchmarks against published results (pogema)",
                        description="Benchmarks against published results.",
                        epilog=examples("warehouse benchmark pogema --suite warehouse --seeds 0-9 --out out/pogema"))
    kinds = add_subcommands(bench, "benchmark", "BENCHMARK")
    p = add_command(kinds, "pogema", "POGEMA's lifelong MAPF benchmark, in POGEMA 1.3.0's own environment",
                    description=__doc__,
                    epilog=examples("warehouse benchmark pogema --suite warehouse --seeds 0-9 --planner pibt --out out/pw",
                                    "warehouse benchmark pogema --suite random --maps 0-9 --agents 8,16 --out out/pr",
                                    "warehouse benchmark pogema --suite warehouse --planner qtable-gpibt,gpibt "
                                    "--policy-dir out/policies --out out/pl",
                                    "warehouse benchmark pogema --suite warehouse --from out/pw --out out/pw"))
    p.add_argument("--suite", required=True, choices=("warehouse", "random"),
                   help="wfi_warehouse (seeds 0-127, 32-192 agents) or the random maps (000-127, 8-64 agents)")
    p.add_argument("--agents", help="comma-separated agent counts (default: all the suite's)")
    p.add_argument("--seeds", help="warehouse seeds, e.g. 0-9 or 0,3,5 (default 0-9)")
    p.add_argument("--maps", help="random maps by number, e.g. 0-9 (default 0-9)")
    p.add_argument("--planner", help="planner(s), comma-separated: the bridge's baseline, pibt, pibt-fleet, or "
                                     "any registry planner, with options as NAME:KEY=VALUE:... (e.g. gpibt:contra=0; "
                                     "qtable and qtable-gpibt need --policy-dir; default: warehouse.planners.DEFAULT)")
    p.add_argument("--policy-dir", metavar="DIR",
                   help="folder of the qtable planners' policies, one per map (SUITE-MAP.npz): a missing one is "
                        "trained there first (warehouse.pogema.learned, its defaults) and reused by later runs "
                        "(default: none; required by a planner that needs a policy)")
    p.add_argument("--policy-train", metavar="KEY=VALUE:...",
                   help="training options of the policies --policy-dir lacks (fields of warehouse.pogema.learned."
                        "TrainConfig, e.g. episodes=48:update=sarsa; a cached policy must match them; default: "
                        "TrainConfig's defaults)")
    p.add_argument("--jobs", type=int, help="instances in parallel (default: one per core)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or Ray (RAY_ADDRESS or a local Ray; needs the [ray] extra)")
    p.add_argument("--out", help="folder for the CSVs and manifest.json (default: none; required unless --from)")
    p.add_argument("--from", dest="from_dirs", nargs="+", metavar="DIR",
                   help="run nothing: print the table of finished runs (their pogema_SUITE.csv, or the partial "
                        "CSV of an interrupted one) over the instances --seeds/--maps/--agents name, every planner "
                        "on the same ones, an instance a resumed run repeats counted once; with --out, write their merged "
                        "summary_SUITE.csv there, and a merge manifest unless the folder holds a run's own "
                        "(default: run)")
    p.add_argument("--quiet", action="store_true", help="no line per finished instance")
    p.set_defaults(func=run)


def parse_numbers(text: str, flag: str) -> list[int]:
    """``0-9``, ``0,3,5`` or a mix (``0-4,7``) as a sorted list without repeats."""
    out: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise UsageError(f"{flag}: the range {part} runs backwards")
                out.update(range(lo, hi + 1))
            elif part:
                out.add(int(part))
        except ValueError as exc:
            if isinstance(exc, UsageError):
                raise
            raise UsageError(f"{flag}: expected numbers like 0-9 or 0,3,5, got {text!r}") from None
    if not out:
        raise UsageError(f"{flag}: no numbers given")
    return sorted(out)


def select(args: argparse.Namespace) -> tuple[list[Any], list[str]]:
    """The published instances the options name, and the planners; `UsageError` on anything unknown."""
    from warehouse.pogema.bridge import default_planner, parse_planner, planner_names

    chosen = select_instances(args)
    planners = [p.strip() for p in (args.planner or default_planner()).split(",") if p.strip()]
    if not planners:
        raise UsageError(f"--planner: no planner named in {args.planner!r}")
    for p in planners:
        if p.split(":")[0] not in planner_names():
            raise UsageError(f"--planner: unknown planner {p.split(':')[0]!r} (expected one of {', '.join(planner_names())})")
        try:
            parse_planner(p)
        except ValueError as exc:
            raise UsageError(f"--planner: {exc}") from None
    return chosen, planners


def select_instances(args: argparse.Namespace) -> list[Any]:
    """The published instances --seeds / --maps / --agents name (default seeds or maps 0-9, every count)."""
    from warehouse.pogema.published import instances

    suite = args.suite
    known = instances(suite)
    if suite == "warehouse":
        if args.maps:
            raise UsageError("--maps: the warehouse suite has one map; choose instances with --seeds")
        seeds = parse_numbers(args.seeds or "0-9", "--seeds")
        have = sorted({k.seed for k in known})
        missing = [s for s in seeds if s not in have]
        if missing:
            raise UsageError(f"--seeds: no published instances for seed(s) {missing} (the suite has "
                             f"{have[0]}-{have[-1]})")
        chosen = [k for k in known if k.seed in seeds]
    else:
        if args.seeds:
            raise UsageError("--seeds: the random suite has one seed per map; choose instances with --maps")
        maps = [f"{MAP_PREFIX}{m:03d}" for m in parse_numbers(args.maps or "0-9", "--maps")]
        have_maps = sorted({k.map_name for k in known})
        missing_maps = [m for m in maps if m not in have_maps]
        if missing_maps:
            raise UsageError(f"--maps: no published instances for {missing_maps[0]} (the suite has "
                             f"{have_maps[0]} to {have_maps[-1]})")
        chosen = [k for k in known if k.map_name in maps]
    counts = sorted({k.num_agents for k in known})
    if args.agents:
        agents = parse_numbers(args.agents, "--agents")
        bad = [a for a in agents if a not in counts]
        if bad:
            raise UsageError(f"--agents: the {suite} suite has no instances with {bad} agents "
                             f"(it has {', '.join(map(str, counts))})")
        chosen = [k for k in chosen if k.num_agents in agents]
    return chosen


def run(args: argparse.Namespace) -> int:
    from warehouse.pogema.bridge import (
        BridgeError,
        Instance,
        InstanceResult,
        needs_policy,
        run_instance,
    )
    from warehouse.pogema.venv import POGEMA_VERSION, VenvError, ensure_venv

    if args.from_dirs:
        return report(args)
    if not args.out:
        raise UsageError("--out: required (the folder for the CSVs), unless --from is given")
    keys, planners = select(args)
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs: must be at least 1, got {args.jobs}")
    backend = "ray" if args.backend == "ray" else "process"
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise UsageError("--backend ray: Ray is not installed (pip install -e '.[ray]', "
                             "or use --backend local)") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    load_before = os.getloadavg()
    commit = _commit()
    try:
        python = ensure_venv(lambda line: print(line, file=sys.stderr, flush=True))
    except VenvError as exc:
        print(f"warehouse benchmark pogema: error: {exc}", file=sys.stderr)
        return 2
    try:
        policies = _policies(args, keys, planners)
    except ValueError as exc:
        print(f"warehouse benchmark pogema: error: {exc}", file=sys.stderr)
        return 2
    items = [Instance(args.suite, k.map_name, k.seed, k.num_agents, p, str(python),
                      policy=str(policies[k.map_name][0]) if needs_policy(p) else None)
             for p in planners for k in keys]
    total = len(items)
    jobs = min(args.jobs or os.cpu_count() or 1, total)
    manifest: dict[str, Any] = {
        "command": "warehouse benchmark pogema " + " ".join(_argv(args)),
        "commit": commit, "date": datetime.fromtimestamp(started, UTC).isoformat(timespec="seconds"),
        "finished": False, "load": {"before_1_5_15min": [round(x, 2) for x in load_before], "cpus": os.cpu_count()},
        "jobs": jobs, "backend": args.backend, "pogema": POGEMA_VERSION, "python": platform.python_version(),
        "instances": total,
    }
    if policies:
        manifest["policies"] = {m: {"file": str(path), "trained_now_s": None if secs is None else round(secs, 1),
                                    "training_seconds": _training_seconds(path)}
                                for m, (path, secs) in sorted(policies.items())}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")  # an interrupted run keeps it
    finished = 0
    columns = [f.name for f in fields(InstanceResult)]
    partial = out / f"pogema_{args.suite}.partial.csv"
    write_csv(partial, [], columns)

    def done(r: InstanceResult) -> None:
        nonlocal finished
        finished += 1
        with open(partial, "a", newline="", encoding="utf-8") as fh:  # an interrupted run keeps what it finished
            csv.DictWriter(fh, fieldnames=columns).writerow(asdict(r))
        if not args.quiet:
            print(f"[{finished}/{total}] {r.map_name} seed {r.seed}, {r.num_agents} agents, {r.planner}: "
                  f"avg_throughput {r.avg_throughput:.3f} (ceiling {r.ceiling_throughput:.3f}), planner "
                  f"{r.planner_ms_median:.2f} ms/step (p95 {r.planner_ms_p95:.2f}), refused moves "
                  f"{r.refused_moves}", file=sys.stderr, flush=True)

    from curricula.sweeps import run_sweep

    print(f"{total} instance(s) on {args.suite} ({len(keys)} x {len(planners)} planner(s)), "
          f"{args.jobs or os.cpu_count()} job(s), backend {args.backend}", file=sys.stderr, flush=True)
    try:
        results = run_sweep(run_instance, items, InstanceResult, backend=backend,  # type: ignore[arg-type]
                            workers=jobs, on_done=done)
    except BridgeError as exc:
        print(f"warehouse benchmark pogema: error: {exc}", file=sys.stderr)
        return 1
    results.sort(key=lambda r: (planners.index(r.planner), r.num_agents, r.map_name, r.seed))
    rows = summary(args.suite, results, planners)
    csv_path, summary_path = out / f"pogema_{args.suite}.csv", out / f"summary_{args.suite}.csv"
    write_csv(csv_path, [asdict(r) for r in results], columns)
    partial.unlink()
    write_csv(summary_path, rows, list(rows[0]))
    manifest.update(finished=True, wall_s=round(time.time() - started, 1),
                    files=[csv_path.name, summary_path.name])
    manifest["load"]["after_1_5_15min"] = [round(x, 2) for x in os.getloadavg()]
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    print(table(args.suite, keys, rows, planners))
    refused = [r for r in results if r.refused_moves]
    print(f"wrote {csv_path}, {summary_path} and {out / 'manifest.json'}")
    if refused:
        worst = max(refused, key=lambda r: r.refused_moves)
        print(f"warehouse benchmark pogema: {len(refused)} instance(s) had refused moves (a planner output with "
              f"conflicts); most: {worst.refused_moves} on {worst.map_name} seed {worst.seed}, "
              f"{worst.num_agents} agents, {worst.planner}", file=sys.stderr)
        return 1
    return 0


def _policies(args: argparse.Namespace, keys: list[Any], planners: list[str]) -> dict[str, tuple[Path, float | None]]:
    """Per map of `keys`, its policy file and the seconds it took to train now (None: cached), when a planner
    needs one (`warehouse.pogema.learned.ensure_policy`: trained once per map, then reused)."""
    from warehouse.pogema.bridge import needs_policy
    from warehouse.pogema.learned import ensure_policy

    if not any(needs_policy(p) for p in planners):
        return {}
    if not args.policy_dir:
        raise UsageError(f"--policy-dir: required by planner {next(p for p in planners if needs_policy(p))!r} "
                         "(the folder of its per-map policies, trained there when missing)")
    cfg = train_config(args.policy_train)
    out: dict[str, tuple[Path, float | None]] = {}
    for m in sorted({k.map_name for k in keys}):
        path, secs = ensure_policy(args.policy_dir, args.suite, m, cfg,
                                   progress=lambda line: print(line, file=sys.stderr, flush=True))
        if secs is not None:
            print(f"trained {path} in {secs:.1f} s", file=sys.stderr, flush=True)
        out[m] = (path, secs)
    return out


def train_config(text: str | None) -> Any:
    """``KEY=VALUE:KEY=VALUE`` (`warehouse.pogema.learned.TrainConfig` fields, Python literals) as a TrainConfig."""
    import ast
    from dataclasses import fields as dc_fields

    from warehouse.pogema.learned import TrainConfig

    options: dict[str, Any] = {}
    known = [f.name for f in dc_fields(TrainConfig)]
    for part in (text or "").split(":"):
        if not part:
            continue
        key, eq, value = part.partition("=")
        if not eq or key not in known:
            raise UsageError(f"--policy-train: expected KEY=VALUE with KEY one of {', '.join(known)}, got {part!r}")
        try:
            options[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            options[key] = value
    if isinstance(options.get("agents"), list | int):
        options["agents"] = tuple(options["agents"]) if isinstance(options["agents"], list) else (options["agents"],)
    try:
        return TrainConfig(**options)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"--policy-train: {exc}") from None


def _training_seconds(path: Path) -> float:
    from warehouse.policy import load_policy

    return float(load_policy(path).metadata["training_seconds"])


def read_results(path: Path) -> list[Any]:
    """The rows of a ``pogema_SUITE.csv`` as `InstanceResult` objects; a bad file names itself and the row."""
    from warehouse.pogema.bridge import InstanceResult

    types = {f.name: f.type for f in fields(InstanceResult)}
    cast = {"int": int, "float": float, "str": str}
    out = []
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            for k, row in enumerate(csv.DictReader(fh), start=2):
                try:
                    out.append(InstanceResult(**{n: cast[str(types[n])](row[n]) for n in types}))
                except (KeyError, TypeError, ValueError):
                    raise UsageError(f"{path}: line {k} is not a row of InstanceResult's columns") from None
    except OSError as exc:
        raise UsageError(f"--from: cannot read {path}: {exc.strerror}") from None
    return out


def report(args: argparse.Namespace) -> int:
    """``--from DIR ...``: the table of finished runs, merged (every planner must cover the same instances)."""
    from warehouse.pogema.published import Key

    wanted = set(select_instances(args))
    commit = _commit()  # before this merge writes anything
    results: list[Any] = []
    for folder in args.from_dirs:
        path = Path(folder) / f"pogema_{args.suite}.csv"
        partial = path.with_suffix(".partial.csv")
        if not path.exists() and partial.exists():
            path = partial
            print(f"{folder}: an interrupted run; using the instances it finished ({path.name})", file=sys.stderr)
        results += [r for r in read_results(path) if Key(r.map_name, r.seed, r.num_agents) in wanted]
    results = _once(results)
    if args.planner:
        results = [r for r in results if r.planner in args.planner.split(",")]
    planners = list(dict.fromkeys(r.planner for r in results))
    covered = {p: sorted((r.map_name, r.seed, r.num_agents) for r in results if r.planner == p) for p in planners}
    first = covered[planners[0]] if planners else []
    for p in planners:
        if covered[p] != first:
            raise UsageError(f"--from: {p} ran on other instances than {planners[0]} ({len(covered[p])} against "
                             f"{len(first)}): their means would not compare")
    if not results:
        raise UsageError(f"--from: no results in {', '.join(args.from_dirs)}")
    rows = summary(args.suite, results, planners)
    print(table(args.suite, [Key(m, s, n) for m, s, n in first], rows, planners))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(out / f"summary_{args.suite}.csv", rows, list(rows[0]))
        print(f"wrote {out / f'summary_{args.suite}.csv'}")
        path = out / "manifest.json"
        try:
            old = json.loads(path.read_text()) if path.exists() else {}
        except (OSError, json.JSONDecodeError):
            old = None
        if not isinstance(old, dict) or (old and "merged" not in old):
            print(f"{path}: a run's own manifest (or not one of ours), kept as it is", file=sys.stderr)
        else:
            path.write_text(json.dumps(merge_manifest(args, old, commit), indent=2) + "\n")
            print(f"wrote {path}")
    return 0


def merge_manifest(args: argparse.Namespace, old: dict[str, Any], commit: str) -> dict[str, Any]:
    """The manifest of a ``--from`` merge: `old` (a merge manifest of the same folder, possibly of the other
    suite) with this suite's merging command and merged runs replaced."""
    merged: dict[str, Any] = dict(old.get("merged", {}))
    runs = []
    for folder in args.from_dirs:
        try:
            m = json.loads((Path(folder) / "manifest.json").read_text())
        except (OSError, json.JSONDecodeError):
            m = {}
        runs.append({"folder": folder, **{k: m.get(k) for k in ("command", "commit", "date", "load", "finished")}})
    flags = [a for a in _argv(args) if not a.startswith(("--backend ", "--out ", "--jobs "))]
    command = ("warehouse benchmark pogema " + " ".join(flags) + " --from " + " ".join(args.from_dirs)
               + f" --out {args.out}")
    merged[args.suite] = {"command": command, "runs": runs}
    return {"command": "; ".join(v["command"] for v in merged.values()), "commit": commit,
            "date": datetime.now(UTC).isoformat(timespec="seconds"),
            "load": "see the merged runs' manifests (under merged): a merge runs nothing", "merged": merged}


def _once(results: list[Any]) -> list[Any]:
    """Each planner's instance once: a run resumed in another folder repeats the instances the first one had
    finished when it stopped. The repeats must agree on the throughput (a run planned by the clock, with a time
    budget, need not: name only one of its folders); the first folder's row is kept."""
    first: dict[tuple[str, str, int, int], Any] = {}
    for r in results:
        key = (r.planner, r.map_name, r.seed, r.num_agents)
        if key not in first:
            first[key] = r
        elif first[key].avg_throughput != r.avg_throughput:
            raise UsageError(f"--from: {r.planner} on {r.map_name} seed {r.seed} with {r.num_agents} agents appears "
                             f"twice with different throughputs ({first[key].avg_throughput} and "
                             f"{r.avg_throughput}): name only one of the runs")
    if len(first) < len(results):
        print(f"--from: {len(results) - len(first)} repeated instance(s) counted once", file=sys.stderr)
    return list(first.values())


def summary(suite: str, results: list[Any], planners: list[str]) -> list[dict[str, Any]]:
    """Per agent count: one row per planner of ours, per published algorithm, and the ceiling."""
    from warehouse.pogema.published import Key, means

    by_agents: dict[int, list[Any]] = {}
    for r in results:
        by_agents.setdefault(r.num_agents, []).append(r)
    keys = {Key(r.map_name, r.seed, r.num_agents) for r in results}
    published = means(suite, keys)
    rows: list[dict[str, Any]] = []
    for agents, rs in sorted(by_agents.items()):
        n_inst = len({(r.map_name, r.seed) for r in rs})
        for p in planners:
            mine = [r for r in rs if r.planner == p]
            rows.append({"suite": suite, "num_agents": agents, "instances": len(mine), "name": p, "kind": "ours",
                         "avg_throughput": statistics.fmean(r.avg_throughput for r in mine),
                         "planner_ms_median": statistics.fmean(r.planner_ms_median for r in mine),
                         "planner_ms_p95": max(r.planner_ms_p95 for r in mine),
                         "refused_moves": sum(r.refused_moves for r in mine)})
        for name, per_agents in published.items():
            value = per_agents.get(agents)
            rows.append({"suite": suite, "num_agents": agents, "instances": n_inst, "name": name,
                         "kind": "published", "avg_throughput": "" if value is None else value,
                         "planner_ms_median": "", "planner_ms_p95": "", "refused_moves": ""})
        ceiling = {(r.map_name, r.seed): r.ceiling_throughput for r in rs}
        rows.append({"suite": suite, "num_agents": agents, "instances": n_inst, "name": "ceiling",
                     "kind": "no-interaction ceiling", "avg_throughput": statistics.fmean(ceiling.values()),
                     "planner_ms_median": "", "planner_ms_p95": "", "refused_moves": ""})
    return rows


def table(suite: str, keys: list[Any], rows: list[dict[str, Any]], planners: list[str]) -> str:
    """The summary as a text table: agents, ours, every published algorithm, ceiling, our ms per step."""
    names = list(dict.fromkeys(r["name"] for r in rows))
    published = [n for n in names if n not in planners and n != "ceiling"]
    cols = [*planners, *published, "ceiling"]
    width = max(9, *(len(c) + 1 for c in cols))
    which = (f"seeds {_span(sorted({k.seed for k in keys}))}" if suite == "warehouse" else
             f"maps {_span(sorted({int(k.map_name.removeprefix(MAP_PREFIX)) for k in keys}))}")
    lines = [f"POGEMA lifelong, {suite}, {which}: avg_throughput (targets reached / 256 steps), mean over "
             "the same instances; ours first, then the published algorithms, then the no-interaction ceiling",
             "agents " + "".join(f"{c:>{width}}" for c in cols) + "   planner ms/step (median; p95 max)"]
    for agents in sorted({r["num_agents"] for r in rows}):
        at = {r["name"]: r for r in rows if r["num_agents"] == agents}
        cells = []
        for c in cols:
            v = at[c]["avg_throughput"] if c in at else ""
            cells.append(f"{v:>{width}.3f}" if isinstance(v, float) else f"{'-':>{width}}")
        ms = ", ".join(f"{p} {at[p]['planner_ms_median']:.2f} ({at[p]['planner_ms_p95']:.2f})" for p in planners)
        lines.append(f"{agents:>6} " + "".join(cells) + f"   {ms}")
    if any(r["kind"] == "published" and r["avg_throughput"] == "" for r in rows):
        lines.append("-: the algorithm's published file lacks some of these instances")
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


def _span(values: list[int]) -> str:
    """Sorted distinct numbers as ranges: ``0-9,13-31``."""
    runs: list[list[int]] = []
    for v in values:
        if runs and v == runs[-1][-1] + 1:
            runs[-1].append(v)
        else:
            runs.append([v])
    return ",".join(f"{r[0]}-{r[-1]}" if len(r) > 2 else ",".join(map(str, r)) for r in runs)


def _argv(args: argparse.Namespace) -> list[str]:
    out = [f"--suite {args.suite}"]
    for flag in ("agents", "seeds", "maps", "planner", "policy_dir", "policy_train", "jobs"):
        value = getattr(args, flag, None)
        if value is not None:
            out.append(f"--{flag.replace('_', '-')} {value}")
    out += [f"--backend {args.backend}", f"--out {args.out}"]
    return out


def _commit() -> str:
    """The checkout's commit (with ``-dirty`` when files differ from it), or "unknown" outside git."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")

